"""``torsionchain sweep``: design sweeps over stiffness, inertia, run-up time and damping, on Dask.

Each design point scales the base chain (``c_scale`` on every link stiffness, ``J_scale`` on the
inertias of the driven masses 1..N), and sets the run-up time ``tp`` (braking ``tT = 2 tp``,
acceleration ``eps0 = speed / tp`` so every move ends at the same speed) and the absorption
coefficient ``psi``.

Evaluators
----------
``closed-form`` (vectorized over points; eigen-decompositions stacked in numpy):

* ``k1_rad_s``: first natural frequency of the fixed-end chain;
* ``residual_rad``: amplitude of the residual vibration of mass ``s`` (default 2) right after
  braking, summed over the modes, from the closed form of eq 26: mode m's deviation ``y`` and
  rate ``y'`` at ``tT`` give ``A_sm = |rho_sm| eps0 sqrt(y^2 + (y'/k_m)^2)``; without damping
  ``A_sm = 4 |rho_sm| eps0 sin^2(k_m tp / 2)``, zero at ``k_m tp = 2 pi n``;
* ``quasi_static_rad``: ``eps0 sigma_s(0)`` (eq 25 at p = 0), the error during the run-up;
* ``harmonic_rad``: steady-state amplitude of the last mass under ``M31 sin(nu t)`` (eq 24).

Damping in the transient is the equivalent viscous damping of the loss factor ``psi / 2 pi`` at
the first mode (``b = lambda c``, ``lambda = psi / (2 pi k1)``, so ``zeta_1 = psi / 4 pi``).

``fmu``: runs the fixed-end FMU for each point (the FMU is loaded once per worker process and
reset for every run; parallelism comes from processes, since pythonfmu instances share one
interpreter per process).  The FMU file is checked (:func:`check_fmu`: its model description
names ``GearTrainFixedEnd`` and has the variables a point sets and reads) and the table's path
(:func:`check_table_path`) before the cluster starts, so bad input fails in a second with one
line, not after the work.

Cluster runs (:func:`run_sweep`): the work is split by the cluster's actual threads, closed-form
chunks sized from the cost per point measured on the client, each task building its own points
(a 1e8-point grid never exists in one piece), results streamed in the grid's order to CSV
(``repr`` floats) or Parquet; a client path is resolved before the run and the FMU's bytes go to
workers that cannot read it; with no worker the run stops after ``timeout`` with one line.
:func:`torsionchain.cluster.cluster_client` is the one way this package opens a cluster (the Monte Carlo studies of
:mod:`torsionchain.tolerance` use it too).

This module is long because the grid, its two evaluators, the cluster driver and the table
writer share one chunk layout (row ranges of the grid); each part is a short function.
"""
from __future__ import annotations

import math
import os
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .chain import Chain, chain_matrix
from .cluster import ONE_BLAS_THREAD, cluster_client  # noqa: F401 - re-exported (__all__)
from .modal import modal_analysis, modal_poles
from .params import FOUR_MASS_DAMPING_KEYS, FOUR_MASS_KEYS, GearTrain, ParameterError, check_positive

__all__ = ["SweepGrid", "parse_range", "closed_form_points", "run_sweep", "check_fmu", "check_table_path",
           "check_sweep_size", "MAX_AXIS_VALUES", "MAX_GRID_POINTS", "MAX_FMU_POINTS", "MAX_FMU_STEPS",
           "write_table", "plot_sweep", "cluster_client", "plan_chunk", "FIXED_END_MODEL", "TABLE_SUFFIXES",
           "ONE_BLAS_THREAD"]

COLUMNS = ("c_scale", "J_scale", "tp_s", "psi")
_GRID_FIELDS = ("c_scale", "J_scale", "tp", "psi")
#: the four-mass parameters (``params.FOUR_MASS_KEYS``) a design point scales: J1..J3 and c01..c23
_DRIVEN_INERTIA_KEYS = tuple(k for k in FOUR_MASS_KEYS if k.startswith("J") and k != "J0")
_STIFFNESS_KEYS = tuple(k for k in FOUR_MASS_KEYS if k.startswith("c"))
#: the model the FMU evaluator runs
FIXED_END_MODEL = "GearTrainFixedEnd"
#: table formats :func:`write_table` writes (Parquet needs pyarrow)
TABLE_SUFFIXES = (".csv", ".parquet")

#: values of one swept variable: 8 MB of float64; a design axis needs hundreds (the default tp: 400)
MAX_AXIS_VALUES = 1_000_000
#: points of a closed-form grid: built and written in chunks, so the memory stays bounded; at about
#: 1.2e5 points/s per core (one BLAS thread) 1e8 points are 15 core-minutes and a CSV of about 15 GB
MAX_GRID_POINTS = 100_000_000
#: points of an FMU grid: its points and its table are held whole (72 bytes a point), and every
#: point is at least one FMU reset and run
MAX_FMU_POINTS = 1_000_000
#: FMU steps over the whole FMU grid (as ``cosim`` bounds a run: 1e8 steps of tens of
#: microseconds each are hours of work)
MAX_FMU_STEPS = 100_000_000


def parse_range(field: str, text: str) -> np.ndarray:
    """``"a"`` → [a];  ``"a:b:n"`` → n points from a to b (linear);  ``"a,b,c"`` → a list.

    At most :data:`MAX_AXIS_VALUES` values; the count is checked before any array is made."""
    try:
        if ":" in text:
            a, b, n = text.split(":")
            n = int(n)
            if n < 1:
                raise ValueError
            if n > MAX_AXIS_VALUES:
                raise ParameterError(field, text, f"{n} values; at most {MAX_AXIS_VALUES} per variable")
            return np.linspace(float(a), float(b), n)
        values = text.split(",")
        if len(values) > MAX_AXIS_VALUES:
            raise ParameterError(field, text, f"{len(values)} values; at most {MAX_AXIS_VALUES} per variable")
        return np.array([float(x) for x in values])
    except ParameterError:
        raise
    except ValueError:
        raise ParameterError(field, text, "must be a number, a list a,b,c or a range start:stop:count") from None


@dataclass
class SweepGrid:
    c_scale: np.ndarray
    J_scale: np.ndarray
    tp: np.ndarray
    psi: np.ndarray

    def __post_init__(self):
        for name in ("c_scale", "J_scale", "tp", "psi"):
            v = np.atleast_1d(np.asarray(getattr(self, name), float))
            bad = ~np.isfinite(v) | ((v < 0) if name == "psi" else (v <= 0))
            if bad.any():                              # the first bad value, by the scalar checks' words
                x = float(v[np.argmax(bad)])
                if name == "psi":
                    raise ParameterError("psi", x, "must be finite and >= 0")
                check_positive(name, x)

    def check_design(self, params: dict | None = None, speed: float = 30.0) -> None:
        """Every point's design inside :data:`~torsionchain.params.RANGES`, checked on the grid's
        extremes before any work (a point outside gives no accurate answer, or none).

        ``params``: the four-mass parameters scaled (default ``PAPER_PHYSICAL``, which reduces to
        the closed form's chain).  Each scaled stiffness and inertia is monotone in its scale, so
        the extreme scales bound them; the dampings ``b = psi c / (2 pi k1)`` are checked at the
        largest ``psi`` and the four corners of the scales; the run-up's acceleration
        ``speed / tp`` must be finite.  Raises :class:`ParameterError` naming the grid's field.
        """
        from .params import FOUR_MASS_RANGE, RANGES  # noqa: PLC0415
        from .presets import PAPER_PHYSICAL  # noqa: PLC0415

        params = dict(PAPER_PHYSICAL if params is None else params)
        for name, keys in (("c_scale", _STIFFNESS_KEYS), ("J_scale", _DRIVEN_INERTIA_KEYS)):
            lo = max(RANGES[FOUR_MASS_RANGE[k]][0] / params[k] for k in keys)
            hi = min(RANGES[FOUR_MASS_RANGE[k]][1] / params[k] for k in keys)
            v = np.atleast_1d(np.asarray(getattr(self, name), float))
            for x in (v.min(), v.max()):
                if not lo <= x <= hi:
                    raise ParameterError(name, float(x), f"outside [{lo:.3g}, {hi:.3g}]: the scaled "
                                                         f"{', '.join(keys)} must stay inside params.RANGES")
        tp = np.atleast_1d(np.asarray(self.tp, float))
        with np.errstate(over="ignore"):
            eps_ok, brake_ok = np.isfinite(speed / tp.min()), np.isfinite(2 * tp.max())
        if not (eps_ok and brake_ok):
            x = tp.min() if not eps_ok else tp.max()
            raise ParameterError("tp", float(x), f"gives an infinite run-up acceleration or braking time "
                                                 f"(speed = {speed!r} rad/s)")
        psi = float(np.max(self.psi))
        cs = np.atleast_1d(np.asarray(self.c_scale, float))
        js = np.atleast_1d(np.asarray(self.J_scale, float))
        for c in {float(cs.min()), float(cs.max())}:
            for j in {float(js.min()), float(js.max())}:
                try:
                    _point_params(params, c, j, psi)
                except ParameterError as e:
                    raise ParameterError("psi", psi, f"gives {e.field} = {e.value!r} at c_scale = {c:g}, "
                                                     f"J_scale = {j:g}: {e.reason}") from None

    @property
    def shape(self) -> tuple:
        """Values per variable, in the order of :data:`COLUMNS`."""
        return tuple(np.atleast_1d(getattr(self, n)).size for n in _GRID_FIELDS)

    @property
    def size(self) -> int:
        return math.prod(self.shape)          # a Python int: no int64 wrap-around for a huge grid

    def points_range(self, start: int, stop: int) -> np.ndarray:
        """Points ``start:stop`` of :meth:`points` (row-major over c, J, tp, psi), built alone, so a
        task makes its own chunk of a 1e8-point grid."""
        idx = np.unravel_index(np.arange(start, stop), self.shape)
        return np.column_stack([np.atleast_1d(np.asarray(getattr(self, n), float))[i]
                                for n, i in zip(_GRID_FIELDS, idx)]).reshape(-1, 4)

    def points(self) -> np.ndarray:
        """All combinations, shape (P, 4) in the order of :data:`COLUMNS`."""
        return self.points_range(0, self.size)


def closed_form_points(points: np.ndarray, J, c, speed: float = 30.0, body: int = 2, M31: float = 50.0,
                       nu: float = 350.0) -> np.ndarray:
    """Evaluate design points in closed form, vectorized.  Returns (P, 4) results:
    ``k1_rad_s, residual_rad, quasi_static_rad, harmonic_rad`` (see module docstring)."""
    P = points.shape[0]
    cs, js, tp, psi = points.T
    J = np.asarray(J, float)
    c = np.asarray(c, float)
    Jd = J[None, 1:] * js[:, None]                         # (P, n)
    cc = c[None, :] * cs[:, None]                          # (P, n)
    K = chain_matrix(cc, fixed_end=True)                   # eq 14: C from the link stiffnesses
    r = 1.0 / np.sqrt(Jd)
    S = r[:, :, None] * K * r[:, None, :]
    lam, W = np.linalg.eigh(S)                             # stacked symmetric eigenproblems
    V = r[:, :, None] * W                                  # mass-normalized modes: alpha = 1
    k = np.sqrt(lam)                                       # (P, n)
    g = np.einsum("ps,psm->pm", Jd, V)                     # g_m = (J 1)^T h_m
    rho = V * (g / lam)[:, None, :]                        # rho[s, m] = g_m h_ms / gamma_m
    eps0 = speed / tp
    lam_d = psi / (2 * np.pi * k[:, 0])                    # b = lam c: zeta_m = lam k_m / 2
    beta = lam_d[:, None] * lam                           # modal damping (alpha = 1)
    p1, p2 = modal_poles(1.0, beta, lam)                  # complex pair, or two real (overdamped)
    s = body - 1
    # jumps +eps0 at 0, -2 eps0 at tp, +eps0 at tT = 2 tp; tau_i = tT - t_i
    taus = (2 * tp[:, None], tp[:, None], np.zeros((P, 1)))
    dj = (1.0, -2.0, 1.0)
    y = sum(d * (p2 * np.exp(p1 * tau) - p1 * np.exp(p2 * tau)) for d, tau in zip(dj, taus)) / (p1 - p2)
    yd = sum(d * p1 * p2 * (np.exp(p1 * tau) - np.exp(p2 * tau)) for d, tau in zip(dj, taus)) / (p1 - p2)
    # mode m's deviation from rest at tT and its rate; amplitude sqrt(y^2 + (y'/k)^2)
    amp = np.abs(rho[:, s, :]) * eps0[:, None] * np.hypot(y.real, yd.real / k)
    residual = amp.sum(axis=1)
    quasi = eps0 * np.abs(rho[:, s, :].sum(axis=1))
    # eq 24: positional damping b = psi c / (2 pi nu): e_33 = sum h_m3^2 / (gamma_m (1 - nu^2/k^2 + j psi/2pi))
    den = lam * (1 - nu**2 / lam + 1j * psi[:, None] / (2 * np.pi))
    harm = M31 * np.abs(np.sum(V[:, -1, :] ** 2 / den, axis=1))
    return np.column_stack([k[:, 0], residual, quasi, harm])


# ----------------------------------------------------------------------------- FMU evaluator
_FMU_CACHE: dict = {}


def _worker_fmu(fmu_path):
    """``(slave, value references, [started])`` of ``fmu_path``, loaded once per worker process."""
    key = str(fmu_path)
    if key not in _FMU_CACHE:
        from fmpy import extract, read_model_description  # noqa: PLC0415
        from fmpy.fmi2 import FMU2Slave  # noqa: PLC0415

        md = read_model_description(key)
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(key),
                        modelIdentifier=md.coSimulation.modelIdentifier, instanceName="sweep")
        fmu.instantiate()
        _FMU_CACHE[key] = (fmu, {v.name: v.valueReference for v in md.modelVariables}, [False])
    return _FMU_CACHE[key]


def _point_params(params: dict, cs: float, js: float, psi: float) -> tuple:
    """The four-mass parameters of one design point and its k1: stiffnesses times ``cs``, driven
    inertias times ``js``, dampings ``b = lambda c`` with ``lambda = psi / (2 pi k1)``."""
    p = dict(params)
    for kk in _STIFFNESS_KEYS:
        p[kk] = params[kk] * cs
    for kk in _DRIVEN_INERTIA_KEYS:
        p[kk] = params[kk] * js
    k1 = modal_analysis(Chain.from_train(GearTrain.four_mass(**p)).fixed_end()).k[0]
    lam = psi / (2 * np.pi * k1)
    for b, c in zip(FOUR_MASS_DAMPING_KEYS, _STIFFNESS_KEYS):
        p[b] = lam * p[c]
    GearTrain.four_mass(**p)      # the whole point within params.RANGES before any FMU sees it (a bad point never reaches fmi2Fatal)
    return p, k1


def _fmu_task(points, fmu_path, params, speed, body, dt, data=None):
    """Run the fixed-end FMU for each point (in a worker process; the FMU is loaded once); rows of
    the points and their residual.  ``data``: the FMU's bytes, for a worker that cannot read the path."""
    fmu, vr, started = _worker_fmu(_local_copy(fmu_path, data))
    out = np.empty((points.shape[0], 1))
    vin = [vr["phi0"], vr["w0"], vr["eps0"], vr["Mc"]]
    for i, (cs, js, tp, psi) in enumerate(points):
        p, k1 = _point_params(params, cs, js, psi)
        if started[0]:
            fmu.reset()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.setReal([vr[nm] for nm in p], [float(v) for v in p.values()])
        fmu.exitInitializationMode()
        started[0] = True
        eps0 = speed / tp
        n_steps = int(round(2 * tp / dt))
        h = 2 * tp / n_steps
        t = 0.0
        for _ in range(n_steps):
            fmu.setReal(vin, [0.0, 0.0, eps0 if t < tp - 1e-12 else -eps0, 0.0])
            fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            t += h
        th, dth = fmu.getReal([vr[f"theta{body}"]]), fmu.getReal([vr[f"dtheta{body}"]])
        # after braking, theta_body oscillates in the first mode about 0: amplitude from the state
        out[i, 0] = math.hypot(th[0], dth[0] / k1)
    return np.hstack([points, out])


def check_fmu(path, body: int = 2) -> Path:
    """``path`` as the fixed-end FMU a sweep can run, checked without instantiating it.

    Raises :class:`ParameterError` (field ``fmu``) for a missing or unreadable file, a file that
    is not an FMU, an FMU of another model, or one without the inputs, parameters and outputs a
    design point uses (``phi0 w0 eps0 Mc``, the four-mass parameters, ``theta<body>``,
    ``dtheta<body>``).
    """
    import zipfile  # noqa: PLC0415

    p = Path(path)
    if not p.is_file():
        raise ParameterError("fmu", str(path), "no such file (build it: torsionchain build)")
    try:
        from fmpy import read_model_description  # noqa: PLC0415
    except ImportError:
        raise ParameterError("fmu", str(path), "the FMU evaluator needs fmpy: pip install "
                                               "'torsionchain[fmu,sweep]'") from None
    try:
        md = read_model_description(str(p))
    except (zipfile.BadZipFile, KeyError, OSError, ValueError) as exc:
        raise ParameterError("fmu", str(path), f"not an FMU: {str(exc)[:120]}") from None
    except Exception as exc:  # noqa: BLE001 - fmpy raises what lxml raises for a bad XML
        raise ParameterError("fmu", str(path), f"unreadable model description: {str(exc)[:120]}") from None
    if md.modelName != FIXED_END_MODEL:
        raise ParameterError("fmu", str(path), f"is the FMU of {md.modelName!r}; the sweep needs "
                                               f"{FIXED_END_MODEL}.fmu (torsionchain build)")
    if md.coSimulation is None:
        raise ParameterError("fmu", str(path), "has no co-simulation interface")
    names = {v.name for v in md.modelVariables}
    need = ["phi0", "w0", "eps0", "Mc", *FOUR_MASS_KEYS, f"theta{body}", f"dtheta{body}"]
    missing = [n for n in need if n not in names]
    if missing:
        raise ParameterError("fmu", str(path), f"lacks the variables {', '.join(missing)}; rebuild it "
                                               "(torsionchain build)")
    return p


def _stream(p: Path) -> bool:
    """A device node or FIFO without a suffix (``/dev/stdout``): written as CSV."""
    return not p.suffix and p.exists() and not p.is_file() and not p.is_dir()


def check_table_path(path) -> Path:
    """``path`` as a table :func:`write_table` can write: a known suffix (CSV for a device or
    FIFO such as ``/dev/stdout``), pyarrow for Parquet."""
    import importlib.util  # noqa: PLC0415

    p = Path(path)
    if _stream(p):
        return p                          # /dev/stdout, a FIFO: CSV
    if p.suffix.lower() not in TABLE_SUFFIXES:
        raise ParameterError("out", str(path), f"unknown table format {p.suffix or '(no suffix)'!r}; "
                                               f"use {' or '.join(TABLE_SUFFIXES)}")
    if p.suffix.lower() == ".parquet" and importlib.util.find_spec("pyarrow") is None:
        raise ParameterError("out", str(path), "writing Parquet needs pyarrow (pip install pyarrow); "
                                               "or write .csv")
    if p.is_dir():
        raise ParameterError("out", str(path), "is a directory; give a file name")
    return p


# ----------------------------------------------------------------------------- cluster
TARGET_TASK_S = 1.0          # work per task (Dask's overhead per task is about a millisecond)
MIN_TASK_S = 0.05            # ... never below this, even to balance the threads
TASKS_PER_THREAD = 4         # tasks per cluster thread, for balance, where tasks stay above MIN_TASK_S
IN_FLIGHT_PER_THREAD = 3     # tasks submitted ahead per thread: the results waiting to be written stay few
KEEP_MAX = 5_000_000         # a streamed table is also kept in memory (for the plot) up to this many points


def plan_chunk(n_points: int, cost_per_point: float, n_threads: int) -> int:
    """Points per task from the measured cost per point [s]: about :data:`TARGET_TASK_S` of work,
    fewer so every thread gets :data:`TASKS_PER_THREAD` tasks, but never under :data:`MIN_TASK_S`."""
    cost = max(float(cost_per_point), 1e-12)
    chunk = math.ceil(TARGET_TASK_S / cost)
    balance = math.ceil(n_points / (TASKS_PER_THREAD * max(1, n_threads)))
    chunk = min(chunk, max(balance, math.ceil(MIN_TASK_S / cost)))
    return int(max(1, min(chunk, n_points, 1_000_000)))


def _cost_closed_form(grid: SweepGrid, J, c, speed, body) -> float:
    """Seconds per point of :func:`closed_form_points` here (one BLAS thread, best of two)."""
    from .threads import single_blas_thread  # noqa: PLC0415

    pts = grid.points_range(0, min(grid.size, 2048))
    best = math.inf
    with single_blas_thread():
        for _ in range(2):
            t0 = time.perf_counter()
            closed_form_points(pts, J, c, speed=speed, body=body)
            best = min(best, time.perf_counter() - t0)
    return best / pts.shape[0]


def _closed_form_range(grid: SweepGrid, start: int, stop: int, J, c, speed, body) -> np.ndarray:
    """Rows ``start:stop`` of the table: the points and their closed-form values (in a worker)."""
    from .threads import single_blas_thread  # noqa: PLC0415

    pts = grid.points_range(start, stop)
    with single_blas_thread():
        return np.hstack([pts, closed_form_points(pts, J, c, speed=speed, body=body)])


def _readable(path: str) -> bool:
    return os.path.isfile(path) and os.access(path, os.R_OK)


def _identity(x):
    return x


def _ship_fmu(client, path: Path):
    """``None`` if every worker reads ``path``, else a future of the FMU's bytes: a task (the bytes
    held once in the graph), so unlike scattered data it is recomputed when its worker is lost."""
    if all(client.run(_readable, str(path)).values()):
        return None
    return client.submit(_identity, path.read_bytes(), pure=False)


def _local_copy(fmu_path: str, data) -> str:
    """The FMU on this worker: ``fmu_path`` if readable, else its shipped bytes in a temp file."""
    if data is None or _readable(fmu_path):
        return fmu_path
    import hashlib  # noqa: PLC0415
    import tempfile  # noqa: PLC0415

    from .files import atomic_path  # noqa: PLC0415

    dest = Path(tempfile.gettempdir()) / f"tc_sweep_{hashlib.sha256(data).hexdigest()[:16]}.fmu"
    if not dest.is_file():
        with atomic_path(dest, "fmu") as tmp:
            Path(tmp).write_bytes(data)
    return str(dest)


# ----------------------------------------------------------------------------- tables
class _TableWriter:
    """Rows appended to a CSV (shortest round-trip ``repr`` floats) or Parquet (float64 columns,
    one row group per write) file, written atomically (:func:`~torsionchain.files.atomic_path`)."""

    def __init__(self, path, cols):
        self.path, self.cols = check_table_path(path), list(cols)
        self.parquet = self.path.suffix.lower() == ".parquet"

    def __enter__(self):
        from .files import atomic_path  # noqa: PLC0415

        self._ctx = atomic_path(self.path, "out")
        tmp = self._ctx.__enter__()
        if self.parquet:
            import pyarrow as pa  # noqa: PLC0415
            import pyarrow.parquet as pq  # noqa: PLC0415

            self._schema = pa.schema([(c, pa.float64()) for c in self.cols])
            self._w = pq.ParquetWriter(str(tmp), self._schema)
        else:
            self._w = open(tmp, "w", encoding="ascii", newline="\n")  # noqa: SIM115 - closed in __exit__
            self._w.write(",".join(self.cols) + "\n")
        return self

    #: rows turned into text at a time (a CSV row's Python floats and text are ~30 times its bytes)
    CSV_BLOCK = 65_536

    def write(self, rows: np.ndarray) -> None:
        rows = np.asarray(rows, float)
        if self.parquet:
            import pyarrow as pa  # noqa: PLC0415

            self._w.write_table(pa.table({c: rows[:, i] for i, c in enumerate(self.cols)}, schema=self._schema))
            return
        for k in range(0, rows.shape[0], self.CSV_BLOCK):
            block = rows[k:k + self.CSV_BLOCK].tolist()
            self._w.write("\n".join(",".join(map(repr, r)) for r in block) + "\n")

    def __exit__(self, *exc):
        self._w.close()
        return self._ctx.__exit__(*exc)


def write_table(path, cols, table) -> Path:
    """CSV (``repr`` floats: they read back exactly) or Parquet for a ``.parquet`` path (pyarrow),
    written atomically; other suffixes are refused (:func:`check_table_path`)."""
    with _TableWriter(path, cols) as w:
        w.write(np.asarray(table, float).reshape(-1, len(cols)))
    return w.path


# ----------------------------------------------------------------------------- driver
class _Progress:
    """``sweep: 3/12 tasks, 120000/480000 points, 2.3e+05 points/s`` on stderr."""

    def __init__(self, on: bool, tasks: int, points: int):
        self.on, self.tasks, self.points, self.t0 = on, tasks, points, time.perf_counter()

    def __call__(self, done: int, points_done: int) -> None:
        if self.on:
            rate = points_done / max(time.perf_counter() - self.t0, 1e-9)
            print(f"\rsweep: {done}/{self.tasks} tasks, {points_done}/{self.points} points, {rate:.3g} points/s",
                  end="\n" if done == self.tasks else "", file=sys.stderr, flush=True)


def _tasks(client, grid, evaluator, base, speed, body, chunk, fmu_path, dt):
    """The calls and their row indices: contiguous closed-form ranges, or points dealt round-robin
    to the FMU tasks (a run's cost grows with tp).  The grid (small) travels in every call, not
    scattered: a task of a lost worker reruns elsewhere, scattered data would be lost with it."""
    from .presets import PAPER_PHYSICAL  # noqa: PLC0415

    threads = max(1, sum(client.nthreads().values()))
    P = grid.size
    if evaluator == "closed-form":
        chunk = chunk or plan_chunk(P, _cost_closed_form(grid, base.J, base.c, speed, body), threads)
        spans = [(i, min(i + chunk, P)) for i in range(0, P, chunk)]
        calls = [(_closed_form_range, grid, a, b, base.J, base.c, speed, body) for a, b in spans]
        return calls, [range(a, b) for a, b in spans], chunk, threads   # ranges: no index arrays held
    data = _ship_fmu(client, fmu_path)
    n_parts = min(P, TASKS_PER_THREAD * threads) if not chunk else max(1, math.ceil(P / chunk))
    pts = grid.points()
    idx = [np.arange(k, P, n_parts) for k in range(n_parts)]
    calls = [(_fmu_task, pts[i], str(fmu_path), PAPER_PHYSICAL, speed, body, dt, data) for i in idx]
    return calls, idx, math.ceil(P / n_parts), threads


def _collect(client, calls, idx, P, ncols, writer, keep: bool, progress: _Progress, window: int):
    """Run ``calls`` with at most ``window`` in flight (a new one as each ends: the memory stays
    bounded) and put the rows in the grid's order, streamed to ``writer`` as soon as the rows
    before them are in."""
    from dask.distributed import as_completed  # noqa: PLC0415

    table = np.empty((P, ncols)) if keep else None
    contiguous = all(len(i) and i[-1] - i[0] == len(i) - 1 for i in idx)
    pos, queue, ac = {}, iter(range(len(calls))), as_completed()

    def submit_next():
        j = next(queue, None)
        if j is not None:
            fut = client.submit(*calls[j], pure=False)
            pos[fut.key] = j
            ac.add(fut)

    for _ in range(window):
        submit_next()
    ready, nxt, done, pts_done = {}, 0, 0, 0
    for fut in ac:
        j = pos.pop(fut.key)
        rows = fut.result()
        fut.release()
        submit_next()
        done += 1
        pts_done += rows.shape[0]
        if keep or not contiguous:
            i = idx[j]
            table[slice(i.start, i.stop) if isinstance(i, range) else i] = rows
        if writer is not None and contiguous:
            ready[j] = rows
            while nxt in ready:
                writer.write(ready.pop(nxt))
                nxt += 1
        progress(done, pts_done)
    if writer is not None and not contiguous:
        writer.write(table)
    return table


def check_sweep_size(grid: SweepGrid, evaluator: str = "closed-form", dt: float = 1e-3, kept: bool = False) -> int:
    """The grid's point count, refused (:class:`ParameterError` field ``grid``, or ``tp``) before
    any work where it cannot fit: more than :data:`MAX_GRID_POINTS` points, or for the FMU
    evaluator more than :data:`MAX_FMU_POINTS` points or :data:`MAX_FMU_STEPS` steps (each point
    runs ``round(2 tp / dt)`` steps, so ``tp >= dt``); ``kept`` (no table file to stream to):
    at most :data:`KEEP_MAX` points."""
    shape = grid.shape
    P = math.prod(shape)
    dims = " x ".join(str(n) for n in shape)
    limit, why = MAX_GRID_POINTS, "for the closed form"
    if evaluator == "fmu":
        limit, why = MAX_FMU_POINTS, "for the FMU evaluator (its table is held whole)"
    if kept and KEEP_MAX < limit:
        limit, why = KEEP_MAX, "without a table file to stream to (the table is held whole)"
    if P > limit:
        raise ParameterError("grid", P, f"points (c_scale x J_scale x tp x psi = {dims}); at most {limit:.0e} {why}")
    if evaluator == "fmu":
        check_positive("dt", dt)
        tp = np.atleast_1d(np.asarray(grid.tp, float))
        if tp.min() < dt:
            raise ParameterError("tp", float(tp.min()), f"shorter than the FMU's step dt = {dt!r} s")
        steps = float(np.rint(2 * tp / dt).sum()) * (P // tp.size)
        if steps > MAX_FMU_STEPS:
            raise ParameterError("grid", P, f"points take {steps:.3g} FMU steps of {dt:g} s (2 tp / dt each); "
                                            f"at most {MAX_FMU_STEPS:.0e}")
    return P


def run_sweep(grid: SweepGrid, evaluator: str = "closed-form", scheduler=None, n_workers: int = 2,
              chunk: int | None = None, speed: float = 30.0, body: int = 2, fmu_path=None, dt: float = 1e-3,
              progress: bool = True, out=None, timeout: float = 60.0):
    """Evaluate every grid point on Dask; returns ``(columns, table, info)``.

    ``scheduler``: address of an existing ``dask.distributed`` scheduler, else a LocalCluster with
    ``n_workers`` processes (one thread each).  The work is split by the cluster's threads
    (``client.nthreads()``): closed-form chunks from the cost per point measured here
    (:func:`plan_chunk`; ``chunk`` overrides), FMU points dealt to ``4 x threads`` tasks.  The
    FMU path is resolved here; workers that cannot read it get its bytes.  ``out``: the table is
    streamed to this file (CSV or Parquet) in the grid's order; the returned table is then None
    above :data:`KEEP_MAX` points.  ``timeout``: seconds to wait for a worker.  ``progress``:
    tasks done/total and points/s on stderr.
    """
    from .presets import preset_chain  # noqa: PLC0415

    if evaluator not in ("closed-form", "fmu"):
        raise ParameterError("evaluator", evaluator, "must be 'closed-form' or 'fmu'")
    if evaluator == "fmu":
        if fmu_path is None:
            raise ParameterError("fmu", None, "an FMU sweep needs the path of GearTrainFixedEnd.fmu "
                                              "(build it with torsionchain build)")
        fmu_path = check_fmu(fmu_path, body).resolve()     # the client's path: workers run elsewhere
    if chunk is not None and (isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1):
        raise ParameterError("chunk", chunk, "must be an integer >= 1")
    check_positive("speed", speed)
    check_sweep_size(grid, evaluator, dt, kept=out is None)
    grid.check_design(speed=speed)
    writer = _TableWriter(out, []) if out is not None else None
    base = preset_chain("paper")
    P = grid.size
    cols = list(COLUMNS) + (["k1_rad_s", "residual_rad", "quasi_static_rad", "harmonic_rad"]
                            if evaluator == "closed-form" else ["residual_rad"])
    if progress:
        print(f"sweep: {P} points, {evaluator} evaluator, "
              + (f"scheduler {scheduler}" if scheduler else f"starting {n_workers} local worker(s)") + " ...",
              file=sys.stderr, flush=True)
    with cluster_client(scheduler, n_workers, timeout) as client:
        t0 = time.perf_counter()
        calls, idx, chunk, threads = _tasks(client, grid, evaluator, base, speed, body, chunk, fmu_path, dt)
        keep = out is None or P <= KEEP_MAX
        window = IN_FLIGHT_PER_THREAD * threads
        bar = _Progress(progress, len(calls), P)
        if writer is not None:
            writer.cols = cols
            with writer:
                table = _collect(client, calls, idx, P, len(cols), writer, keep, bar, window)
        else:
            table = _collect(client, calls, idx, P, len(cols), None, True, bar, window)
        wall = time.perf_counter() - t0         # the sweep itself, not the cluster's start or shutdown
        workers = len(client.nthreads())
    info = {"points": int(P), "wall_time_s": wall, "evaluator": evaluator, "workers": workers,
            "threads": threads, "tasks": len(calls), "chunk": int(chunk), "points_per_s": P / wall}
    if out is not None:
        info["table"] = str(writer.path)
    return cols, table, info


def _label_log_axis(axis, values) -> None:
    """Ticks of a log axis at the swept ``values``, each labelled (``%g``), no minor labels."""
    from matplotlib.ticker import FixedLocator, FuncFormatter, NullFormatter, NullLocator  # noqa: PLC0415

    axis.set_major_locator(FixedLocator(values))
    axis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
    axis.set_minor_locator(NullLocator())
    axis.set_minor_formatter(NullFormatter())


def _residual_vs_tp(ax, cols, table, sel) -> None:
    ci = {c: i for i, c in enumerate(cols)}
    res = table[:, ci["residual_rad"]]
    floor = max(res[sel].max(), 1e-300) * 1e-8      # exact zeros (k1 tp = 2 pi n) drawn at the floor
    for psi in np.unique(table[sel, 3]):
        s2 = sel & np.isclose(table[:, 3], psi)
        o = np.argsort(table[s2, 2])
        ax.semilogy(table[s2, 2][o], np.maximum(res[s2][o], floor), lw=0.9, marker="." if s2.sum() < 40 else None,
                    label=f"psi = {psi:g}")
    if "k1_rad_s" in ci:
        tp = np.sort(np.unique(table[sel, 2]))
        env = res[sel].max() * tp.min() / tp
        ax.semilogy(tp, env, "k--", lw=0.8, label=r"$\propto 1/t_p$ envelope")
    c0, j0 = table[sel, 0][0], table[sel, 1][0]
    ax.set_title(f"residual vs run-up time (c_scale = {c0:g}, J_scale = {j0:g})", fontsize=9)
    ax.set_xlabel("run-up time tp [s]")
    ax.set_ylabel("residual vibration [rad]")


def _residual_vs_scale(ax, cols, table, scales) -> None:
    ci = {c: i for i, c in enumerate(cols)}
    allv = []
    for col, marker in zip(scales, "os"):
        vals = np.unique(table[:, ci[col]])
        worst = [table[np.isclose(table[:, ci[col]], v), ci["residual_rad"]].max() for v in vals]
        ax.loglog(vals, worst, marker=marker, lw=1.0, label=f"vs {col}")
        allv.extend(vals)
    _label_log_axis(ax.xaxis, np.unique(allv))
    ax.set_title("worst residual over tp and psi", fontsize=9)
    ax.set_xlabel("scale factor [-]")
    ax.set_ylabel("max residual [rad]")


def plot_sweep(path, cols, table):
    """Residual against tp (per psi, with the ``1/tp`` envelope of the closed form), and the
    worst residual against the c and J scales; a panel is drawn only for a variable swept over
    two values or more (one design point: its value, said in words).  Returns the figure."""
    from .plots import _plt, label_log_axis, legend_outside, save

    plt = _plt()
    ci = {c: i for i, c in enumerate(cols)}
    n_unique = {c: np.unique(table[:, ci[c]]).size for c in COLUMNS}
    scales = [c for c in ("c_scale", "J_scale") if n_unique[c] > 1]
    panels = (["tp"] if n_unique["tp_s"] > 1 else []) + (["scale"] if scales else [])
    if not panels and n_unique["psi"] > 1:
        panels = ["psi"]
    fig, axes = plt.subplots(1, max(len(panels), 1), figsize=(6.5 * max(len(panels), 1), 4.4), squeeze=False)
    axes = list(axes[0])
    if not panels:
        ax = axes[0]
        ax.set_axis_off()
        r = table[0, ci["residual_rad"]]
        ax.text(0.5, 0.5, f"one design point: c_scale = {table[0, 0]:g}, J_scale = {table[0, 1]:g}, "
                          f"tp = {table[0, 2]:g} s\nresidual = {r:.4g} rad (psi = {table[0, 3]:g})",
                ha="center", va="center", transform=ax.transAxes)
        fig.tight_layout()
        return save(fig, path)
    for ax, panel in zip(axes, panels):
        if panel == "tp":
            base_c = table[np.argmin(np.abs(table[:, 0] - np.median(table[:, 0]))), 0]
            base_j = table[np.argmin(np.abs(table[:, 1] - np.median(table[:, 1]))), 1]
            sel = np.isclose(table[:, 0], base_c) & np.isclose(table[:, 1], base_j)
            _residual_vs_tp(ax, cols, table, sel)
        elif panel == "psi":
            o = np.argsort(table[:, 3])
            ax.semilogy(table[o, 3], table[o, ci["residual_rad"]], "o-", lw=1.0, label="residual")
            ax.set_title(f"residual vs psi (c_scale = {table[0, 0]:g}, J_scale = {table[0, 1]:g}, "
                         f"tp = {table[0, 2]:g} s)", fontsize=9)
            ax.set_xlabel("absorption coefficient psi [-]")
            ax.set_ylabel("residual vibration [rad]")
        else:
            _residual_vs_scale(ax, cols, table, scales)
        ax.grid(alpha=0.3, which="both")
        label_log_axis(ax.yaxis)
        legend_outside(ax)
    fig.tight_layout()
    return save(fig, path)
