"""The bench's measurement helpers, against hand-made costs (no timing in the test)."""
import itertools

import pytest

from torsionchain.bench import format_report, missed, paired_ratio, targets, unmeasured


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


def _doc():
    return {"machine": {"python": "3.11", "platform": "Linux", "processor": "x86_64", "cpus": 2,
                        "blas": "openblas 0.3 (pthreads, 2 threads)"}, "versions": {"numpy": "2"},
            "peers": {"samples": 100001, "core_batch": {"wall_time_s": 0.004, "max_rel_error": 1e-12},
                      "speedup_vs_fastest_peer": 283.0, "speedup_target": 100.0, "ratio_to_floor": 6.8,
                      "floor_target": 5.0, "ratio_to_floor_spread": [6.2, 7.3],
                      "fill_floor": [{"samples": 800001, "pairs": 7, "ratio": 4.2, "ratio_spread": [3.9, 5.3],
                                      "ratio_runs": [4.2] * 7, "core_s": 0.02, "floor_s": 0.005, "target": 5.0},
                                     {"samples": 200001, "pairs": 7, "ratio": 8.5, "ratio_spread": [7.0, 9.1],
                                      "ratio_runs": [8.5] * 7, "core_s": 0.008, "floor_s": 0.001, "target": 8.0}]},
            "memory": {"ratio": 1.06, "target_ratio": 2.0},
            "loaded": {"samples": 800001, "pairs": 11, "burners": 2, "target_ratio": 1.2,
                       "idle": {"ratio": 1.01, "ratio_spread": [0.9, 1.3], "default_s": 0.02, "one_thread_s": 0.02},
                       "busy": {"ratio": 1.1, "ratio_spread": [0.6, 2.0], "default_s": 0.04, "one_thread_s": 0.037},
                       "busy_uncontrolled": {"ratio": 2.2, "ratio_spread": [0.8, 9.0], "default_s": 0.05,
                                             "one_thread_s": 0.02}},
            "scaling": {"samples": {"exponent": 0.98, "fit_range": [10000, 100000]},
                        "masses": {"exponent": 0.5, "fit_range": [4, 64], "samples": 20001},
                        "fmu_step_masses": {"exponent": 0.7, "points": [{"masses": 4, "best_s": 7e-5},
                                                                         {"masses": 32, "best_s": 3.6e-4}]}},
            "sweep": {"closed_form_points_per_s_one_worker": 1.22e5, "closed_form_points_per_s_one_core_in_process": 2e5,
                      "fmu_speedup_2_workers": 1.87},
            "fmu_step": {"steps": 5000,
                         "fmpy": {"ratio": 1.2, "target_ratio": 1.5, "ratio_spread": [1.1, 1.4], "ratio_runs": [1.2] * 5,
                                  "per_step_s": 6e-5, "floor_per_step_s": 5e-5},
                         "libcosim": {"error": "not installed"}}}


def test_targets_and_missed_from_a_hand_made_document():
    doc = _doc()
    t = {e["name"]: e for e in targets(doc)}
    assert t["ratio_to_floor_800001"]["met"] is True and t["ratio_to_floor_800001"]["spread"] == [3.9, 5.3]
    assert t["ratio_to_floor_200001"]["met"] is False and t["ratio_to_floor_200001"]["target"] == 8.0
    assert t["ratio_to_floor_200001"]["status"] == "MISSED"
    assert t["default_vs_one_thread_busy"]["met"] and t["default_vs_one_thread_busy"]["spread"] == [0.6, 2.0]
    assert t["default_vs_one_thread_idle"]["target"] == 1.2 and t["default_vs_one_thread_idle"]["sense"] == "<="
    assert t["speedup_vs_fastest_peer"]["met"] and t["memory_ratio"]["met"] and t["fmu_step_fmpy_ratio"]["met"]
    # a part that could not run: listed as not measured, not a miss
    assert t["fmu_step_libcosim_ratio"]["value"] is None and t["fmu_step_libcosim_ratio"]["met"] is None
    assert t["fmu_step_libcosim_ratio"]["status"] == "not measured"
    assert missed(doc) == ["ratio_to_floor_200001"]
    assert unmeasured(doc) == ["fmu_step_libcosim_ratio"]
    doc["loaded"]["busy"]["ratio"] = 1.25
    assert missed(doc) == ["ratio_to_floor_200001", "default_vs_one_thread_busy"]


def test_targets_of_a_document_without_the_new_parts_are_not_measured():
    t = {e["name"]: e for e in targets({"peers": {"ratio_to_floor": 3.0}})}
    for name in ("ratio_to_floor_800001", "ratio_to_floor_200001", "default_vs_one_thread_idle",
                 "default_vs_one_thread_busy", "closed_form_points_per_s_one_worker"):
        assert t[name]["met"] is None


def test_format_report_gives_every_ratio_with_spread_and_every_target_status():
    doc = _doc()
    doc["targets"] = targets(doc)
    text = format_report(doc)
    assert "{" not in text and "[" not in text                   # readable lines, no dicts or lists
    assert "machine: Python 3.11 on Linux, x86_64, 2 CPUs; BLAS openblas" in text
    assert ("ratio to the numpy fill floor at 800001 samples: 4.2x (median of 7 alternating pairs, spread 3.9..5.3"
            in text)
    assert "at 200001 samples: 8.5x" in text and "target <= 8: MISSED" in text
    assert "default / one BLAS thread, with 2 CPU burners: 1.10 (median of 11 pairs, spread 0.60..2.00" in text
    assert "FMU step (fmpy): time ~ masses^0.70 (4: 70 us, 32: 360 us)" in text
    assert "fmu step via fmpy: 60.0 us vs floor 50.0 us, ratio 1.20 (median of 5 pairs, spread 1.10..1.40" in text
    assert "this run's size, no target): 6.8x (spread 6.2..7.3)" in text
    for e in doc["targets"]:                                    # every target's status is on a line
        if e["met"] is not None and e["name"] != "speedup_vs_fastest_peer":
            assert f"target {e['sense']} {e['target']:g}: {e['status']}" in text, e["name"]
    n_met = sum(e["met"] is True for e in doc["targets"])
    assert text.splitlines()[-1] == (f"targets: {n_met} met, 1 MISSED (ratio_to_floor_200001), 1 not measured "
                                     "(fmu_step_libcosim_ratio)")


def _curve(key, xs, exponent):
    return [{key: x, "best_s": 1e-3 * x**exponent, "median_s": 1.2e-3 * x**exponent,
             "spread_s": [1e-3 * x**exponent, 2e-3 * x**exponent]} for x in xs]


def test_plot_scaling_draws_the_fmu_step_panel_where_measured(tmp_path):
    pytest.importorskip("matplotlib")
    from torsionchain.bench.scaling import fit_exponent, plot_scaling

    samples = [{**r, "floor_fill_s": 1e-5 * r["samples"]} for r in _curve("samples", [1e3, 1e4, 1e5], 1.0)]
    fmu = [{**r, "outputs": 6 * r["masses"] - 2} for r in _curve("masses", [4, 8, 16, 32], 0.5)]
    assert fit_exponent([r["masses"] for r in fmu], [r["best_s"] for r in fmu]) == pytest.approx(0.5)
    doc = {"samples": {"points": samples, "exponent": 1.0, "fit_range": [1e4, 1e5]},
           "masses": {"points": _curve("masses", [4, 8, 16], 2.0), "exponent": 2.0, "samples": 100},
           "fmu_step_masses": {"points": fmu, "exponent": 0.5}}
    fig = plot_scaling(doc, tmp_path / "s.png")
    assert (tmp_path / "s.png").stat().st_size > 0 and len(fig.axes) == 3
    assert "22 outputs" in [t.get_text() for t in fig.axes[2].get_xticklabels()][0]
    doc["fmu_step_masses"] = {"error": "fmpy missing"}
    assert len(plot_scaling(doc, tmp_path / "t.png").axes) == 2


def test_native_step_targets_from_a_hand_made_document():
    """The native FMUs' three speed targets: <= 1 us in the C host, >= 50x cheaper than pythonfmu there,
    <= 1.2x a null native FMU through fmpy."""
    doc = {"native_step": {"c_host_native_ns": 190.0, "c_host_null_ns": 170.0, "c_host_pythonfmu_ns": 49600.0,
                           "pythonfmu_over_native": 49600.0 / 190.0, "fmpy_native_us": 7.05, "fmpy_null_us": 6.96,
                           "fmpy_native_over_null": 7.05 / 6.96}}
    t = {e["name"]: e for e in targets(doc)}
    assert t["native_step_c_host_us"]["value"] == pytest.approx(0.19) and t["native_step_c_host_us"]["met"]
    assert t["native_vs_pythonfmu_c_host"]["met"] and t["native_fmpy_over_null"]["met"]
    slow = {"native_step": dict(doc["native_step"], c_host_native_ns=1500.0, pythonfmu_over_native=33.0)}
    t = {e["name"]: e for e in targets(slow)}
    assert t["native_step_c_host_us"]["met"] is False and t["native_vs_pythonfmu_c_host"]["met"] is False
    assert {e["name"] for e in targets({"native_step": {"error": "no compiler"}})
            if e["name"].startswith("native")} == {"native_step_c_host_us", "native_vs_pythonfmu_c_host",
                                                  "native_fmpy_over_null"}


def test_rattle_targets_from_a_hand_made_document():
    """The rattling native FMU: >= 20x real time and last/first <= 1.5 per stepping, by CPU time;
    a document without the rattle bench has no such target."""
    ok = {"realtime_factor_cpu": 60.0, "realtime_factor_cpu_spread": [56.0, 64.0],
          "last_over_first_cpu": 1.29, "last_over_first_cpu_spread": [1.19, 1.37]}
    doc = {"native_rattle": {"h_1ms": ok, "h_cycling_1_2_3ms": dict(ok, last_over_first_cpu=1.9)}}
    t = {e["name"]: e for e in targets(doc)}
    assert t["rattle_realtime_h_1ms"]["met"] and t["rattle_realtime_h_1ms"]["spread"] == [56.0, 64.0]
    assert t["rattle_last_over_first_h_1ms"]["met"]
    assert t["rattle_last_over_first_h_cycling_1_2_3ms"]["met"] is False
    assert missed(doc) == ["rattle_last_over_first_h_cycling_1_2_3ms"]
    assert not [e for e in targets({}) if e["name"].startswith("rattle")]


def test_format_report_states_the_rattle_figures_and_their_targets():
    r = {"first_s": 0.04, "last_s": 0.05, "first_cpu_s": 0.015, "last_cpu_s": 0.018, "per_event_s": 9e-6,
         "per_event_cpu_s": 4e-6, "last_over_first": 1.2, "last_over_first_spread": [1.1, 1.6],
         "last_over_first_cpu": 1.2, "last_over_first_cpu_spread": [1.19, 1.37], "realtime_factor": 19.0,
         "realtime_factor_cpu": 60.0, "realtime_factor_cpu_spread": [56.0, 64.0]}
    doc = dict(_doc(), native_rattle={"h_1ms": r})
    doc["targets"] = targets(doc)
    text = format_report(doc)
    assert ("native rattle (h_1ms, CPU): 15.0 -> 18.0 ms per simulated second (1.20x, spread 1.19..1.37), "
            "60x real time, 4.0 us per event (target >= 20: met; last/first target <= 1.5: met)") in text
    assert "native rattle (h_1ms, wall): 40.0 -> 50.0 ms" in text
