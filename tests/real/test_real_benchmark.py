"""`python -m benchmarks real` on the Intel excerpt: records, table, summary, resume."""

from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from benchmarks import real_data
from benchmarks.relations import score_relations
from corridor_env.mapfile import read_map
from hardware.logs import read_carmen, read_relations


def _args(tmp_path, excerpt_log, excerpt_relations, *extra: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    real_data.add_arguments(parser)
    return parser.parse_args(["--log", str(excerpt_log), "--relations", str(excerpt_relations),
                              "--out", str(tmp_path / "out"), "--jobs", "1", *extra])


def test_real_benchmark_scores_every_localizer(tmp_path, excerpt_log, excerpt_relations, capsys):
    specs = ["odometry", "icp", "icp:submap_scans=5,keyframe_distance_m=0.1"]
    args = _args(tmp_path, excerpt_log, excerpt_relations, "--localizers", *specs)
    assert real_data.run(args) == 0
    table = capsys.readouterr().out
    for label in ("raw odometry", *specs, "paper: scan matching", "0.220 +/- 0.296"):
        assert label in table
    summary = json.loads((tmp_path / "out" / "real_summary.json").read_text())
    assert summary["relation_count"] == 16 and summary["scans"] == 101
    log, rel = read_carmen(excerpt_log), read_relations(excerpt_relations)
    raw = score_relations(log.laser.stamp, log.laser.odom_pose, rel)
    got = summary["localizers"]["raw odometry"]["trans_m"]
    assert got["mean"] == raw.trans.mean and got["max"] == raw.trans.max
    # integrating the log's own odometry increments reproduces raw odometry
    odo = summary["localizers"]["odometry"]
    assert odo["trans_m"]["mean"] == pytest.approx(raw.trans.mean, abs=1e-9)
    assert summary["localizers"]["icp"]["rot_deg"]["mean"] < raw.rot_deg.mean
    records = sorted((tmp_path / "out" / "records").glob("*.json"))
    assert len(records) == 4
    stamp = [r.stat().st_mtime_ns for r in records]
    assert real_data.run(args) == 0  # a rerun reuses every record
    assert [r.stat().st_mtime_ns for r in records] == stamp
    assert (tmp_path / "out" / "real_trajectories.png").stat().st_size > 0


def test_scan_limit_and_bad_inputs(tmp_path, excerpt_log, excerpt_relations, capsys):
    args = _args(tmp_path, excerpt_log, excerpt_relations, "--localizers", "odometry",
                 "--scans", "40")
    assert real_data.run(args) == 0
    summary = json.loads((tmp_path / "out" / "real_summary.json").read_text())
    assert summary["scans"] == 40 and 0 < summary["relation_count"] < 16
    for extra, message in ((["--localizers", "nonsense"], "nonsense"),
                           (["--localizers", "icp:kernel_m"], "key=value"),
                           (["--localizers", "icp:kernel_m=-1"], "kernel_m"),
                           (["--scans", "1"], "--scans")):
        with pytest.raises(ValueError, match=message):
            real_data.run(_args(tmp_path, excerpt_log, excerpt_relations, *extra))
    missing = _args(tmp_path, tmp_path / "none.clf", excerpt_relations)
    with pytest.raises(ValueError, match="--log .*none.clf: no such file"):
        real_data.run(missing)


def test_parse_spec():
    assert real_data.parse_spec("icp") == ("icp", {})
    assert real_data.parse_spec("icp:submap_scans=20,reference=map,kernel_m=0.02") == (
        "icp", {"submap_scans": 20, "reference": "map", "kernel_m": 0.02})
    with pytest.raises(ValueError, match="no name"):
        real_data.parse_spec(":a=1")
    assert np.isfinite(real_data.PAPER_ROWS[0][1])


def test_a_slam_localizer_is_scored_on_its_final_trajectory_and_maps(
        tmp_path, excerpt_log, excerpt_relations, capsys):
    args = _args(tmp_path, excerpt_log, excerpt_relations, "--localizers", "icp_graph", "icp")
    assert real_data.run(args) == 0
    table = capsys.readouterr().out
    assert "icp_graph (refined)" in table and "loops" in table
    summary = json.loads((tmp_path / "out" / "real_summary.json").read_text())
    graph, icp = summary["localizers"]["icp_graph"], summary["localizers"]["icp"]
    assert graph["refined"] and not icp["refined"]
    assert "online" in graph and graph["loop_closures"] >= 0
    folder = tmp_path / "out" / "maps" / "intel_excerpt_icp_graph"
    grid = read_map(folder / "map.yaml")
    assert grid.resolution == 0.05 and grid.occupied().sum() > 100
    assert (folder / "map_picture.png").stat().st_size > 0
    assert not (tmp_path / "out" / "maps" / "intel_excerpt_icp").exists()  # SLAM only
