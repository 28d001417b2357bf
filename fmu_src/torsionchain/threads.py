"""Thread use of the numerical kernels: one BLAS thread where threads buy nothing.

The batch path (:func:`torsionchain.response.batch_response`, run by
:func:`torsionchain.stepper.propagate`) multiplies tall, thin matrices by small ones (6×6
blocks for the paper's chain).  BLAS threads cannot speed these up, and on a busy machine (a
build, Dask workers with their own BLAS pools on the same cores) they cost an order of
magnitude.  :func:`single_blas_thread` limits the BLAS pool to one thread for a block of code
and restores it afterwards.

It uses :mod:`threadpoolctl` when that is installed and does nothing otherwise.  This module
is not part of the FMU runtime: the FMUs bundle :mod:`torsionchain.stepper` with numpy only,
so the limit is applied by the callers outside the FMUs.
"""
from __future__ import annotations

import contextlib
import sys

__all__ = ["single_blas_thread", "blas_threads"]

try:  # optional: a missing threadpoolctl leaves the thread use as it is
    from threadpoolctl import ThreadpoolController as _Controller
except ImportError:  # pragma: no cover - exercised only without threadpoolctl
    _Controller = None

_controller = None
_modules_seen = -1


def _get_controller():
    """A cached :class:`threadpoolctl.ThreadpoolController` (finding the pools takes milliseconds).

    Built again when modules were imported since (an import may load another BLAS, e.g.
    scipy's own OpenBLAS next to numpy's)."""
    global _controller, _modules_seen  # noqa: PLW0603
    if _Controller is None:
        return None
    if _controller is None or len(sys.modules) != _modules_seen:
        _controller = _Controller()
        _modules_seen = len(sys.modules)
    return _controller


@contextlib.contextmanager
def single_blas_thread():
    """Context manager: the BLAS pools run one thread inside the block (a no-op without threadpoolctl).

    Nested uses are cheap: the limit is set only where a pool runs more than one thread.
    """
    ctl = _get_controller()
    if ctl is None:
        yield
        return
    blas = ctl.select(user_api="blas")
    if all(p.num_threads == 1 for p in blas.lib_controllers):
        yield
        return
    with blas.limit(limits=1):
        yield


def blas_threads() -> list:
    """The thread count of each BLAS pool loaded in this process (empty without threadpoolctl)."""
    ctl = _get_controller()
    if ctl is None:
        return []
    return [p.num_threads for p in ctl.select(user_api="blas").lib_controllers]
