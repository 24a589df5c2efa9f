"""``python -m benchmarks thesis``: the thesis's experiments on its corridor, thesis profile."""

import argparse
import json

import numpy as np

import benchmarks.thesis as thesis
from corridor_env import scenarios
from localizers.features import scan_points, split_merge_vertices


def test_thesis_benchmark_writes_figures_and_the_thesis_counts(tmp_path, capsys):
    parser = argparse.ArgumentParser()
    thesis.add_arguments(parser)
    assert thesis.run(parser.parse_args(["--out", str(tmp_path), "--quick"])) == 0
    names = {p.name for p in tmp_path.iterdir()}
    for figure in ("fig3_2_scan", "fig3_3_split_merge_020", "fig3_4_split_merge_010",
                   "fig4_2_ransac", "fig3_11_association", "fig5_3_8_walls",
                   "fig6_2_local_minimum"):
        assert f"{figure}.png" in names
        assert (tmp_path / f"{figure}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    record = json.loads((tmp_path / "thesis.json").read_text())
    counts = record["experiments"]
    assert {k: v["thesis"] for k, v in counts.items()} == {
        "split_merge_0.20": 16, "split_merge_0.10": 26, "ransac": 18}
    first, *_ = thesis.corridor_scans(0)
    pts, _ = scan_points(first)
    # one connected polyline: its vertices are the features
    assert counts["split_merge_0.20"]["measured"] == len(split_merge_vertices(pts, 0.20)[0])
    # the finer threshold gives the more detailed map, as in thesis 3.2
    assert counts["split_merge_0.10"]["measured"] > counts["split_merge_0.20"]["measured"]
    ransac = counts["ransac"]
    assert ransac["measured"] == int(np.median(ransac["runs"])) and len(ransac["runs"]) == 20
    assert record["local_minimum"]["stuck"]  # the U trap is a local minimum
    assert "estimated_heading_rad" in record["walls"]
    assert record["scenario"] == "itu_corridor" in scenarios.available()
    out = capsys.readouterr().out
    assert "split_merge_0.20" in out and "within +/-30 %" in out


def test_thesis_check_reproduces_counts_and_detects_a_change(tmp_path, capsys):
    parser = argparse.ArgumentParser()
    thesis.add_arguments(parser)
    assert thesis.run(parser.parse_args(["--out", str(tmp_path), "--quick"])) == 0
    assert thesis.run(parser.parse_args(["--check", str(tmp_path)])) == 0
    assert "identical" in capsys.readouterr().out
    path = tmp_path / "thesis.json"
    record = json.loads(path.read_text())
    record["experiments"]["split_merge_0.20"]["measured"] += 1
    path.write_text(json.dumps(record))
    assert thesis.run(parser.parse_args(["--check", str(tmp_path)])) == 1
    assert "experiments.split_merge_0.20" in capsys.readouterr().out
