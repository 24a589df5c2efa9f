"""The planner benchmark: the shortest-path yardstick and a tiny end-to-end sweep."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import pytest
from shapely.geometry import Polygon, box

from benchmarks import planner_suite
from benchmarks.planner_suite import shortest_path_length


def test_shortest_path_in_open_space_is_the_straight_line():
    assert shortest_path_length(box(0, 0, 10, 10), (1, 1), (4, 5)) == pytest.approx(5.0)


def test_shortest_path_goes_around_a_wall_corner():
    # a 10 x 10 room with a wall from (5, 0) to (5, 8), 0.2 m thick: around its top end
    room = box(0, 0, 10, 10).difference(box(4.9, 0, 5.1, 8))
    expected = math.hypot(4.9 - 1, 8 - 1) + 0.2 + math.hypot(9 - 5.1, 8 - 1)
    assert shortest_path_length(room, (1, 1), (9, 1)) == pytest.approx(expected)
    # with clearance the corner is rounded off and the path longer, still finite
    kept = shortest_path_length(room, (1, 1), (9, 1), clearance=0.3)
    assert expected < kept < expected + 1.0


def test_shortest_path_is_infinite_between_disconnected_rooms():
    two = box(0, 0, 4, 4).union(box(6, 0, 10, 4))
    assert math.isinf(shortest_path_length(two, (1, 1), (8, 1)))
    with pytest.raises(ValueError, match="not in the free space"):
        shortest_path_length(Polygon([(0, 0), (1, 0), (1, 1)]), (5, 5), (0.5, 0.2))


def test_suite_runs_records_and_summarizes(tmp_path, capsys):
    parser = argparse.ArgumentParser()
    planner_suite.add_arguments(parser)
    args = parser.parse_args(["--out", str(tmp_path), "--jobs", "1", "--seeds", "1",
                              "--scenarios", "u_trap"])
    assert planner_suite.run(args) == 0
    printed = capsys.readouterr().out
    assert "potential_field" in printed and "dwa" in printed and "path/shortest" in printed
    assert "certified-solvable episodes only" in printed
    summary = json.loads((tmp_path / "summary.json").read_text())
    rows = {r["planner"]: r for r in summary["overall"]}
    assert rows["potential_field"]["stuck_count"] == 1 and rows["potential_field"]["success_pct"] == 0
    assert rows["wavefront"]["success_pct"] == 100 and rows["wavefront"]["path_ratio"] > 1.0
    assert rows["dwa"]["success_pct"] == 100 and rows["dwa"]["wall_hits"] == 0
    assert summary["scanners"] == 2
    (failed,) = summary["failures"]  # the potential field, trapped, with its picture
    assert failed["scenario"] == "u_trap" and failed["seed"] == 0
    assert failed["planner"] == "potential_field" and failed["cause"].startswith("stuck:")
    assert Path(failed["picture"]).exists() and "failed runs (1)" in printed
    assert (tmp_path / "plots" / "success.png").exists()
    assert len(list((tmp_path / "records").glob("*.json"))) == 3
    with pytest.raises(ValueError, match="unknown planner 'astar'"):
        planner_suite.suite_configs(["straight"], 1, ["astar"], "odometry", False, 10)
    with pytest.raises(ValueError, match="--scanners must be 1 or 2"):
        planner_suite.suite_configs(["straight"], 1, ["dwa"], "odometry", False, 10, scanners=3)
    other = planner_suite.suite_configs(["straight", "u_trap"], 2, ["dwa"], "odometry", False, 10,
                                        first_seed=10)
    assert [(c["scenario"], c["seed"]) for c in other] == [
        ("straight", 10), ("straight", 11), ("u_trap", 10), ("u_trap", 11)]
    with pytest.raises(ValueError, match="--first-seed must be >= 0"):
        planner_suite.suite_configs(["straight"], 1, ["dwa"], "odometry", False, 10, first_seed=-1)
