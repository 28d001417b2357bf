"""Run a function in a fresh Python process that ends with ``os._exit``: the one way to load an FMU.

Why a fresh process: pythonfmu 0.7.0 caches the slave module by name (one FMU build per
process), holds one GIL per process, and finalizes its embedded interpreter at process exit,
which can abort (glibc, signal 6) after the results are complete.  So every FMU run of this
package -- the fmpy and libcosim runners, the co-simulation engines, the benchmarks -- goes
through :func:`run_isolated`:

* the parent writes the ``spec`` (JSON) into a private temporary folder, starts
  ``python -c '<_child of this module>' MODULE:FUNCTION SPEC RESULT`` there (own session,
  ``TMPDIR`` and working directory = that folder, this package first on ``PYTHONPATH``) and
  waits up to ``timeout`` seconds; on a timeout, a signal or when it returns, the child's
  whole process group is killed (SIGTERM/SIGHUP to the parent: the children's groups are
  killed, then the parent ends by that signal, :class:`children_end_on_signals`);
* a parent that dies without a chance to clean up (SIGKILL, a crash) takes its child's group
  with it: the child asks the kernel for SIGKILL when its parent dies (Linux,
  ``PR_SET_PDEATHSIG``; it ends at once if the parent is already gone), and a watcher process
  in the child's group kills the whole group when the pipe only the parent holds open reaches
  end-of-file (:func:`_watch_parent`), so grandchildren (Ecos proxies, nested runs) end too;
* the child calls ``FUNCTION(spec, workdir)``, which returns a
  :class:`~torsionchain.timeresp.TimeResponse` or a JSON-able dict, writes it atomically
  and ends with ``os._exit`` after flushing (status 0; 1 with the traceback on stderr if the
  function raised).

Only the standard library and numpy are imported here.
"""
from __future__ import annotations

import importlib
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time as _time
from pathlib import Path
from typing import Mapping

import numpy as np

from ..errors import TorsionchainError
from ..timeresp import TimeResponse

__all__ = ["IsolatedError", "run_isolated", "child_exit", "package_env", "safe_base", "safe_tempdir",
           "children_end_on_signals"]

#: the child's entry: ``_child(argv)`` of this module
_CHILD_ENTRY = "import sys; from torsionchain.hosts.isolated import _child; _child(sys.argv[1:])"

#: the folder that holds the ``torsionchain`` package (put first on the child's PYTHONPATH)
PACKAGE_PARENT = str(Path(__file__).resolve().parents[2])


class IsolatedError(RuntimeError, TorsionchainError):
    """The child process failed or timed out; carries its exit status and output."""

    def __init__(self, message: str, returncode: int | None = None, stdout: str = "", stderr: str = ""):
        super().__init__(message)
        self.returncode = returncode
        self.stdout = stdout
        self.stderr = stderr


def safe_base() -> str:
    """A folder for temporary files whose path is plain ASCII with no ``%`` or ``#``.

    pythonfmu 0.7.0 crashes on FMU resource paths with other characters (it decodes only
    ``%20`` of the URI fmpy percent-encodes), so a ``TMPDIR`` with an accent falls back to
    ``/tmp`` (or the working directory where even that is unsafe).
    """
    base = tempfile.gettempdir()
    if not _path_is_safe(base):
        base = "/tmp" if _path_is_safe("/tmp") and os.access("/tmp", os.W_OK) else str(Path.cwd())
    return base


def safe_tempdir(prefix: str) -> tempfile.TemporaryDirectory:
    """A temporary folder under :func:`safe_base`, removed when the ``with`` block ends."""
    return tempfile.TemporaryDirectory(prefix=prefix, dir=safe_base())


def _path_is_safe(path: str) -> bool:
    return path.isascii() and "%" not in path and "#" not in path


def package_env(tmpdir: str | os.PathLike, extra: Mapping[str, str] | None = None) -> dict:
    """The child's environment: ours, this package first on PYTHONPATH, ``TMPDIR`` = ``tmpdir``.

    libcosim and Ecos unpack FMUs under ``TMPDIR`` and remove them only in destructors that
    ``os._exit`` skips, so the child's ``TMPDIR`` is the run's own folder.  Each child starts
    with one BLAS thread unless ``extra`` says otherwise (small products, shared cores).
    """
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([PACKAGE_PARENT] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    env["TMPDIR"] = str(tmpdir)
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        env.setdefault(var, "1")
    env.update(extra or {})
    return env


def _kill_group(pid: int) -> None:
    try:
        os.killpg(pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError, OSError):
        pass


class _Terminated(BaseException):
    """Raised by the SIGTERM/SIGHUP handler of :class:`children_end_on_signals` (not an ``Exception``)."""

    def __init__(self, signum: int):
        super().__init__(signum)
        self.signum = signum


#: process groups of the children running now (any thread), killed on SIGTERM/SIGHUP
_LIVE: set = set()
_LIVE_LOCK = threading.Lock()


def _kill_live() -> None:
    with _LIVE_LOCK:
        groups = list(_LIVE)
    for pid in groups:
        _kill_group(pid)


class children_end_on_signals:  # noqa: N801 (used as a context manager, like contextlib's)
    """While inside (main thread only): SIGTERM and SIGHUP end the children, then us.

    The children of :func:`run_isolated` live in their own sessions, so a signal to our
    process group or to us alone never reaches them.  Inside this block the handler kills
    every running child's process group (also those started by other threads) and raises;
    on leaving, the previous handlers are restored and the signal is delivered again
    (:func:`_redeliver`), so the process ends as it would have without us (by the signal:
    a shell sees status 128 + signal number) or the caller's own handler runs.  If that
    handler returns, :class:`IsolatedError` is raised.  Off the main thread (where
    handlers cannot be installed) nothing is installed.  :func:`run_isolated` uses it;
    wrap a pool of threads that call :func:`run_isolated` in it as well.
    """

    SIGNALS = tuple(getattr(signal, n) for n in ("SIGTERM", "SIGHUP") if hasattr(signal, n))

    def __init__(self):
        self.previous: dict = {}

    @staticmethod
    def _handler(signum, frame):
        _kill_live()
        raise _Terminated(signum)

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for sig in self.SIGNALS:
                self.previous[sig] = signal.signal(sig, self._handler)
        return self

    def __exit__(self, exc_type, exc, tb):
        for sig, old in self.previous.items():
            signal.signal(sig, old if old is not None else signal.SIG_DFL)
        if exc_type is _Terminated:
            _kill_live()
            _redeliver(exc.signum)
            raise IsolatedError(f"interrupted by signal {signal.Signals(exc.signum).name}") from None
        return False


def _redeliver(signum: int) -> None:
    """Deliver ``signum`` again to this process, under the handler now installed.

    With the default action the process ends by the signal; where the handler ignores it or
    returns, this returns.
    """
    os.kill(os.getpid(), signum)
    if signal.getsignal(signum) == signal.SIG_DFL:      # delivered to another thread: wait for it
        _time.sleep(1.0)
        os._exit(128 + signum)


def run_isolated(target: str, spec: Mapping, *, timeout: float = 600.0, env: Mapping[str, str] | None = None,
                 prefix: str = "tc-run-", files: Mapping[str, bytes] | None = None):
    """Run ``target`` (``"package.module:function"``) on ``spec`` in a fresh process.

    Parameters
    ----------
    target : str
        ``"module:function"``; the function is called as ``function(spec, workdir)``.
    spec : mapping
        JSON-able input of the function.
    timeout : float
        Seconds before the child's process group is killed (:class:`IsolatedError`).
    env : mapping, optional
        Variables added to the child's environment (:func:`package_env`).
    prefix : str
        Prefix of the run's temporary folder.
    files : mapping, optional
        ``{name: bytes}`` written into the run's folder before the child starts.

    Returns
    -------
    TimeResponse or dict
        What the function returned; ``info`` (for a response) or the dict gets ``wall_s``,
        ``stdout`` and ``stderr`` of the child.

    A SIGTERM or SIGHUP while the child runs (called in the main thread) kills the child's
    process group, then ends this process by the same signal (:class:`children_end_on_signals`).
    """
    with children_end_on_signals():
        return _run(target, spec, timeout, env, prefix, files)


def _run(target: str, spec: Mapping, timeout: float, env, prefix: str, files):
    with safe_tempdir(prefix) as tmp:
        spec_file, result_file = Path(tmp) / "spec.json", Path(tmp) / "result.npz"
        spec_file.write_text(json.dumps(dict(spec)))
        for name, data in (files or {}).items():
            (Path(tmp) / name).write_bytes(data)
        # -c, not -m: hosts/__init__ imports this module, and runpy would warn about running it twice
        cmd = [sys.executable, "-c", _CHILD_ENTRY, target, str(spec_file), str(result_file)]
        child_env = package_env(tmp, env)
        watch_r, watch_w = os.pipe()       # the child's group ends when watch_w closes (we die)
        child_env.update({_WATCH_FD: str(watch_r), _PARENT_PID: str(os.getpid())})
        t0 = _time.perf_counter()
        try:
            proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                    env=child_env, cwd=tmp, start_new_session=True, pass_fds=(watch_r,))
        except BaseException:
            os.close(watch_w)
            raise
        finally:
            os.close(watch_r)
        with _LIVE_LOCK:
            _LIVE.add(proc.pid)
        try:
            out, err = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            _kill_group(proc.pid)
            out, err = proc.communicate()
            raise IsolatedError(f"{target}: timed out after {timeout:g} s", None, out, err) from None
        finally:
            _kill_group(proc.pid)      # grandchildren (Ecos proxies), if any; a signal to us lands here too
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            os.close(watch_w)
            with _LIVE_LOCK:
                _LIVE.discard(proc.pid)
        wall = _time.perf_counter() - t0
        if proc.returncode != 0 or not result_file.exists():
            raise IsolatedError(f"{target}: exit {proc.returncode}\n--- stderr ---\n{err[-6000:]}",
                                proc.returncode, out, err)
        result = _read_result(result_file)
    extra = {"wall_s": wall, "stdout": out, "stderr": err}
    if isinstance(result, TimeResponse):
        result.info.update(extra)
    else:
        result.update(extra)
    return result


# ------------------------------------------------------------------------- the result file
def _write_result(path: str, result) -> None:
    tmp = path + ".tmp.npz"
    if isinstance(result, TimeResponse):
        blocks = {}
        for kind in ("outputs", "states", "inputs"):
            a = getattr(result, kind)
            if a is not None:
                blocks[kind] = a
                blocks[kind + "_labels"] = np.array(json.dumps(list(getattr(result, kind[:-1] + "_labels"))))
        np.savez(tmp, kind=np.array("response"), time=result.time, title=np.array(result.title),
                 info=np.array(json.dumps(result.info)), **blocks)
    else:
        np.savez(tmp, kind=np.array("json"), payload=np.array(json.dumps(result)))
    os.replace(tmp, path)


def _read_result(path: Path):
    with np.load(path, allow_pickle=False) as z:
        if str(z["kind"]) == "json":
            return json.loads(str(z["payload"]))
        kw = {}
        for kind in ("outputs", "states", "inputs"):
            if kind in z.files:
                kw[kind] = np.array(z[kind])
                kw[kind[:-1] + "_labels"] = json.loads(str(z[kind + "_labels"]))
        outputs = kw.pop("outputs", None)
        return TimeResponse(np.array(z["time"]), outputs, kw.pop("output_labels", None), title=str(z["title"]),
                            info=json.loads(str(z["info"])), **kw)


def child_exit(code: int) -> None:
    """Flush and end this process with ``os._exit(code)`` (never a normal interpreter exit)."""
    try:
        sys.stdout.flush()
        sys.stderr.flush()
    finally:
        os._exit(code)


#: environment variables of a child: the read end of the watch pipe, the parent's pid
_WATCH_FD, _PARENT_PID = "TORSIONCHAIN_WATCH_FD", "TORSIONCHAIN_PARENT_PID"
_PR_SET_PDEATHSIG = 1     # linux/prctl.h


def _set_parent_death_signal() -> None:
    """Ask the kernel for SIGKILL when the parent thread that started us ends (Linux only).

    The parent thread is the one in :func:`_run`, which waits until this process has ended,
    so it never ends first while its process goes on.
    """
    if not sys.platform.startswith("linux"):
        return
    import ctypes  # noqa: PLC0415

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
    except (OSError, AttributeError):   # pragma: no cover - no prctl: the watcher alone
        pass


def _watch_parent() -> None:
    """End with our parent: the parent-death signal for this process, and a watcher process for
    our whole process group (grandchildren included).

    The watcher (forked here, before any thread of ours does work) holds only the read end of
    the pipe whose write end only the parent holds; at end-of-file (the parent closed it at the
    end of the run, or died) it kills our process group, itself included.  The parent already
    gone before the death signal was set (``getppid`` changed): we end at once.
    """
    fd, ppid = os.environ.pop(_WATCH_FD, None), os.environ.pop(_PARENT_PID, None)
    if fd is None or ppid is None:
        return                            # started by hand: nobody to watch
    fd = int(fd)
    _set_parent_death_signal()
    if os.getppid() != int(ppid):
        os._exit(1)                       # the parent died before the death signal was set
    if os.fork() == 0:                    # the watcher
        try:
            null = os.open(os.devnull, os.O_RDWR)
            for std in (0, 1, 2):         # never hold the parent's stdout/stderr pipes open
                os.dup2(null, std)
            os.closerange(3, fd)
            os.closerange(fd + 1, 1 << 16)
            while True:
                try:
                    if not os.read(fd, 4096):
                        break
                except InterruptedError:  # pragma: no cover
                    continue
            os.killpg(os.getpgrp(), signal.SIGKILL)
        finally:
            os._exit(0)
    os.close(fd)


def _child(argv) -> None:
    code = 1
    try:
        _watch_parent()
        target, spec_file, result_file = argv
        module, _, func = target.partition(":")
        fn = getattr(importlib.import_module(module), func)
        spec = json.loads(Path(spec_file).read_text())
        _write_result(result_file, fn(spec, str(Path(spec_file).parent)))
        code = 0
    except BaseException:  # noqa: BLE001 - the parent reads the traceback from stderr
        import traceback  # noqa: PLC0415

        traceback.print_exc()
    finally:
        child_exit(code)


if __name__ == "__main__":
    _child(sys.argv[1:])
