"""``python -m benchmarks thesis``: figures and counts of the thesis's experiments."""

import argparse
import json

import numpy as np

import benchmarks.thesis as thesis
from localizers.features import scan_points, split_and_merge


def test_thesis_benchmark_writes_figures_and_consistent_counts(tmp_path, capsys):
    parser = argparse.ArgumentParser()
    thesis.add_arguments(parser)
    assert thesis.run(parser.parse_args(["--out", str(tmp_path), "--quick"])) == 0
    names = {p.name for p in tmp_path.iterdir()}
    for figure in ("fig3_2_scan", "fig3_3_split_merge_020", "fig3_4_split_merge_010",
                   "fig4_2_ransac", "fig3_11_association", "fig5_3_8_walls",
                   "fig6_2_local_minimum"):
        assert f"{figure}.png" in names
        assert (tmp_path / f"{figure}.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    counts = json.loads((tmp_path / "counts.json").read_text())
    first, *_ = thesis.corridor_scans(0)
    pts, beams = scan_points(first)
    assert counts["split_merge_0.20"]["segments"] == len(split_and_merge(pts, 0.20, beams=beams))
    assert counts["split_merge_0.20"]["thesis"] == 16
    assert counts["ransac_0.05_20"]["thesis"] == 18
    # on this scan the finer threshold is the more detailed map, as in thesis 3.2
    assert counts["split_merge_0.10"]["segments"] >= counts["split_merge_0.20"]["segments"]
    assert counts["local_minimum"]["stuck"]  # the U trap is a local minimum
    assert np.isfinite(counts["walls"]["scan_1"]["left"])
    out = capsys.readouterr().out
    assert "split & merge 0.20 m" in out and "thesis" in out


def test_thesis_check_reproduces_counts_and_detects_a_change(tmp_path, capsys):
    parser = argparse.ArgumentParser()
    thesis.add_arguments(parser)
    assert thesis.run(parser.parse_args(["--out", str(tmp_path), "--quick"])) == 0
    assert thesis.run(parser.parse_args(["--check", str(tmp_path)])) == 0
    assert "identical" in capsys.readouterr().out
    path = tmp_path / "counts.json"
    counts = json.loads(path.read_text())
    counts["split_merge_0.20"]["segments"] += 1
    path.write_text(json.dumps(counts))
    assert thesis.run(parser.parse_args(["--check", str(tmp_path)])) == 1
    assert "different [split_merge_0.20]" in capsys.readouterr().out
