"""One result type for every time response: :class:`TimeResponse`.

The core's exact stepper, the FMU runners (fmpy, the C host, libcosim, Exudyn) and the
co-simulation masters all return a :class:`TimeResponse`, in the style of python-control's
``TimeResponseData``: ``resp.time``, ``resp.outputs``, ``resp.states``, ``resp.inputs`` and
their labels, and any signal by name, ``resp["theta2"]``.

One difference from python-control, on purpose: **time runs along axis 0** (``outputs`` has
shape ``(n_time, n_outputs)``), as in the CSV files the FMI tools read and write and in the
rest of this package.  ``info`` carries what a run reports besides its signals (engine, wall
time, return code, ...).  Only numpy is imported (the FMUs bundle this module).
"""
from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

__all__ = ["TimeResponse"]


def _block(name: str, values, labels, n_time: int):
    """``values`` as a ``(n_time, len(labels))`` float array, or ``None``; shape errors name ``name``."""
    if values is None:
        if labels:
            raise ValueError(f"{name}_labels: given without {name}")
        return None, ()
    a = np.asarray(values, dtype=float)
    if a.ndim == 1:
        a = a[:, None]
    if a.ndim != 2 or a.shape[0] != n_time:
        raise ValueError(f"{name}: shape {a.shape}, expected ({n_time}, n)")
    labels = tuple(str(s) for s in (labels if labels is not None else
                                    (f"{name[:-1] if name.endswith('s') else name}{i}" for i in range(a.shape[1]))))
    if len(labels) != a.shape[1]:
        raise ValueError(f"{name}_labels: {len(labels)} labels for {a.shape[1]} columns")
    return a, labels


class TimeResponse:
    """A sampled time response with named signals.

    Parameters
    ----------
    time : array_like, shape (n,)
        Sample times [s], non-decreasing.
    outputs : array_like, shape (n, ny) or (n,), optional
    output_labels : sequence of str, optional
    states, state_labels, inputs, input_labels : as ``outputs``
    title : str
        What was run (``"GearTrainFixedEnd.fmu in fmpy"``).
    info : dict
        Anything else the run reports (``wall_s``, ``engine``, ``returncode``, ...).
    """

    def __init__(self, time, outputs=None, output_labels: Sequence[str] | None = None, *,
                 states=None, state_labels: Sequence[str] | None = None,
                 inputs=None, input_labels: Sequence[str] | None = None,
                 title: str = "", info: Mapping | None = None):
        t = np.asarray(time, dtype=float)
        if t.ndim != 1:
            raise ValueError(f"time: shape {t.shape}, expected (n,)")
        if t.size > 1 and np.any(np.diff(t) < 0):
            raise ValueError("time: must be non-decreasing")
        #: sample times [s], shape (n,)
        self.time = t
        #: outputs, shape (n, ny) (or None); column j is ``output_labels[j]``
        self.outputs, self.output_labels = _block("outputs", outputs, output_labels, t.size)
        #: states, shape (n, nx) (or None)
        self.states, self.state_labels = _block("states", states, state_labels, t.size)
        #: inputs, shape (n, nu) (or None)
        self.inputs, self.input_labels = _block("inputs", inputs, input_labels, t.size)
        #: what was run
        self.title = str(title)
        #: what else the run reports
        self.info = dict(info or {})
        self._index = {}
        for kind in ("inputs", "states", "outputs"):      # outputs win a name clash
            for j, name in enumerate(getattr(self, kind[:-1] + "_labels")):
                self._index[name] = (kind, j)

    @classmethod
    def from_signals(cls, time, signals: Mapping[str, Sequence[float]], **kw) -> "TimeResponse":
        """A response whose outputs are the named columns of ``signals`` (in their order)."""
        names = [k for k in signals if k != "time"]
        t = np.asarray(time, dtype=float)
        out = np.column_stack([np.asarray(signals[k], dtype=float) for k in names]) if names else None
        return cls(t, out, names if names else None, **kw)

    # -------------------------------------------------------------------------- access
    @property
    def labels(self) -> tuple:
        """Every signal name: inputs, states, outputs."""
        return tuple(self._index)

    def __contains__(self, name: str) -> bool:
        return name == "time" or name in self._index

    def __getitem__(self, name: str) -> np.ndarray:
        """One signal by name (``"time"`` gives the time)."""
        if name == "time":
            return self.time
        try:
            kind, j = self._index[name]
        except KeyError:
            raise KeyError(f"{name!r}: no such signal; known: {', '.join(self._index)}") from None
        return getattr(self, kind)[:, j]

    @property
    def signals(self) -> dict:
        """``{name: samples}`` for every signal (a view of the arrays, not a copy)."""
        return {name: self[name] for name in self._index}

    def __len__(self) -> int:
        return self.time.size

    def __repr__(self) -> str:
        return (f"TimeResponse({self.title!r}, {self.time.size} samples, outputs={list(self.output_labels)}, "
                f"states={list(self.state_labels)}, inputs={list(self.input_labels)})")

    def at(self, times, rtol: float = 1e-9) -> "TimeResponse":
        """The samples at ``times``, which must be sample times of this response."""
        times = np.atleast_1d(np.asarray(times, dtype=float))
        scale = max(1.0, float(np.max(np.abs(self.time))) if self.time.size else 1.0)
        idx = np.clip(np.searchsorted(self.time, times - rtol * scale), 0, max(self.time.size - 1, 0))
        if self.time.size == 0 or np.max(np.abs(self.time[idx] - times)) > rtol * scale:
            raise ValueError("times: not sample times of this response")
        pick = (lambda a: None if a is None else a[idx])
        return TimeResponse(self.time[idx], pick(self.outputs), self.output_labels or None,
                            states=pick(self.states), state_labels=self.state_labels or None,
                            inputs=pick(self.inputs), input_labels=self.input_labels or None,
                            title=self.title, info=self.info)

    def table(self, names: Sequence[str] | None = None) -> tuple[list[str], np.ndarray]:
        """``(["time", *names], rows)``: the signals as columns, for a CSV file."""
        names = list(self._index) if names is None else list(names)
        cols = [self.time] + [self[n] for n in names]
        return ["time", *names], np.column_stack(cols) if cols else np.empty((0, 0))
