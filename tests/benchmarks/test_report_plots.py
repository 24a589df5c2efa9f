"""Report tables, summaries, paired comparisons and plots."""

import math

import numpy as np
import pytest
from matplotlib.image import imread

from benchmarks import plots
from benchmarks.report import Column, format_table, paired_comparisons, record_value, summarize


def rec(loc, seed, ate, scenario="straight", mode="replay", t=1e-4):
    return {"config": {"localizer": loc, "seed": seed, "scenario": scenario, "mode": mode},
            "result": {"ate_rmse_m": ate}, "timing": {"update_median_s": t}}


def test_record_value_looks_in_result_timing_config():
    r = rec("icp", 3, 0.5)
    assert record_value(r, "ate_rmse_m") == 0.5
    assert record_value(r, "update_median_s") == 1e-4
    assert record_value(r, "seed") == 3
    assert record_value(r, "nothing") is None


def test_summarize_mean_and_std_per_group():
    rows = summarize([rec("a", 0, 1.0), rec("a", 1, 3.0), rec("b", 0, 2.0),
                      rec("b", 1, float("nan"))], ["localizer"], ["ate_rmse_m"])
    assert [r["localizer"] for r in rows] == ["a", "b"]
    assert rows[0]["ate_rmse_m"] == 2.0 and rows[0]["ate_rmse_m_std"] == 1.0
    assert rows[0]["n"] == 2
    assert rows[1]["ate_rmse_m"] == 2.0 and rows[1]["ate_rmse_m_n"] == 1


def test_paired_comparison_matches_scipy_and_counts_wins():
    from scipy.stats import wilcoxon
    a = [0.1, 0.2, 0.15, 0.3, 0.25, 0.12]
    b = [0.3, 0.25, 0.4, 0.35, 0.2, 0.5]
    records = [rec("a", s, v) for s, v in enumerate(a)] + [rec("b", s, v) for s, v in enumerate(b)]
    records.append(rec("b", 99, 1.0))  # unpaired, ignored
    (row,) = paired_comparisons(records, "ate_rmse_m")
    diff = np.subtract(a, b)
    assert row["n"] == 6 and row["a_better"] == 5 and row["b_better"] == 1
    assert row["median_diff"] == pytest.approx(np.median(diff))
    assert row["p_value"] == pytest.approx(wilcoxon(diff).pvalue)


def test_paired_comparison_of_equal_methods_has_no_p_value():
    records = [rec("a", s, 1.0) for s in range(3)] + [rec("b", s, 1.0) for s in range(3)]
    (row,) = paired_comparisons(records, "ate_rmse_m")
    assert row["p_value"] is None and row["median_diff"] == 0.0


def test_table_aligns_columns():
    text = format_table([{"name": "icp", "v": 0.5}, {"name": "split_merge", "v": None}],
                        [Column("method", "name"), Column("ATE [m]", "v", "{:.3f}".format)],
                        title="T")
    lines = text.splitlines()
    assert lines[0] == "T"
    assert lines[1].startswith("method") and lines[1].endswith("ATE [m]")
    assert lines[3].endswith("0.500") and lines[4].endswith("-")
    assert len({len(line) for line in lines[1:4]}) == 1


def test_plots_write_pngs(tmp_path):
    x = np.linspace(0, 10, 50)
    true = np.column_stack([x, np.zeros(50), np.zeros(50)])
    est = true + [0, 0.1, 0]
    walls = [[0, -1, 10, -1], [0, 1, 10, 1]]
    paths = [
        plots.plot_trajectories(tmp_path / "t.png", walls, true, {"a": est}),
        plots.plot_trajectories(tmp_path / "loop.png", walls, None, {"a": est, "b": true}),
        plots.plot_error_vs_distance(tmp_path / "sub" / "e.png", {"a": x}, {"a": np.full(50, 0.1)}),
        plots.plot_update_times(tmp_path / "u.png", {"a": np.full(20, 1e-4), "b": np.full(20, 1e-3)}),
    ]
    for p in paths:
        assert p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        image = imread(p)
        assert image.shape[0] > 300 and image.shape[1] > 500
        assert not math.isclose(float(image[..., :3].std()), 0.0)  # not blank
