"""The campaign's backends figure, read back: not a solid band, every backend's
difference visible on a log scale, the zoom kept.  Built from a hand-made result, no campaign run."""
import numpy as np

from torsionchain.validation.report import backends_figure


class _Res:
    def __init__(self):
        t = np.arange(0, 8.0 + 1e-12, 1e-3)
        cf = np.column_stack([np.sin(2 * np.pi * 58 * t) * 1e-4 * (s + 1) for s in range(3)])
        self.series = {"time": t, "closed form": cf, "fmu": cf + 1e-18, "exudyn": cf + 1e-9}


def test_backends_figure_reads_back():
    fig = backends_figure(_Res())
    full, zoom, diff = fig.axes[:3]
    # 1. the whole run as envelopes (filled areas) and window means, not 8000-sample lines
    assert len(full.collections) >= 3 and all(len(line.get_xdata()) < 1000 for line in full.lines)
    # 2. the zoom: a window around the first switching time (3 s), every backend drawn
    labels = [line.get_label() for line in zoom.lines]
    assert {lab.split(",")[0] for lab in labels} == {"closed form", "fmu", "exudyn"}
    lo, hi = zoom.get_xlim()
    assert 2.9 < lo < 3.0 < hi < 3.1
    # 3. |difference| per backend on a log axis, both visible (1e-18 and ~1e-9 rad apart by decades)
    assert diff.get_yscale() == "log"
    names = {line.get_label().split(":")[0]: line for line in diff.lines}
    assert set(names) == {"fmu", "exudyn"}
    assert np.nanmax(names["fmu"].get_ydata()) < 1e-15 < np.nanmin(names["exudyn"].get_ydata()[1:])
    assert "rad" in diff.get_ylabel() and "rad" in full.get_ylabel()
