"""The bench's measurement helpers, against hand-made costs (no timing in the test)."""
import itertools

import pytest

from torsionchain.bench import missed, paired_ratio, targets


def test_paired_ratio_median_and_spread_by_hand():
    a = iter([3.0, 2.0, 10.0, 2.5, 2.0])      # pair ratios 3, 2, 10, 2.5, 1 (b = 1, 1, 1, 1, 2)
    b = iter([1.0, 1.0, 1.0, 1.0, 2.0])
    m = paired_ratio(lambda: next(a), lambda: next(b), pairs=5)
    assert m["ratio_runs"] == [3.0, 2.0, 10.0, 2.5, 1.0]
    assert m["ratio"] == 2.5 and m["ratio_spread"] == [1.0, 10.0]
    assert m["a_s"] == 2.5 and m["b_s"] == 1.0


def test_paired_ratio_alternates():
    order = []
    counter = itertools.count()
    paired_ratio(lambda: order.append(("a", next(counter))) or 1.0,
                 lambda: order.append(("b", next(counter))) or 1.0, pairs=3)
    assert [k for k, _ in order] == ["a", "b", "a", "b", "a", "b"]
    with pytest.raises(ValueError, match="pairs = 0"):
        paired_ratio(lambda: 1.0, lambda: 1.0, pairs=0)


def test_targets_and_missed_from_a_hand_made_document():
    doc = {"peers": {"speedup_vs_fastest_peer": 283.0, "speedup_target": 100.0, "ratio_to_floor": 6.8,
                     "floor_target": 5.0, "ratio_to_floor_spread": [6.2, 7.3]},
           "memory": {"ratio": 1.06, "target_ratio": 2.0},
           "sweep": {"closed_form_points_per_s_one_worker": 1.22e5, "fmu_speedup_2_workers": 1.87},
           "fmu_step": {"fmpy": {"ratio": 1.2, "target_ratio": 1.5, "ratio_spread": [1.1, 1.4]},
                        "libcosim": {"error": "not installed"}}}
    t = {e["name"]: e for e in targets(doc)}
    assert t["ratio_to_floor"]["met"] is False and t["ratio_to_floor"]["spread"] == [6.2, 7.3]
    assert t["speedup_vs_fastest_peer"]["met"] and t["memory_ratio"]["met"] and t["fmu_step_fmpy_ratio"]["met"]
    assert t["fmu_step_libcosim_ratio"]["value"] is None and not t["fmu_step_libcosim_ratio"]["met"]
    assert missed(doc) == ["ratio_to_floor", "fmu_step_libcosim_ratio"]
