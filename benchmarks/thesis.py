"""``python -m benchmarks thesis``: the thesis's experiments regenerated on a simulated corridor.

Figures (PNG, in ``--out``), each with the feature counts beside the thesis's:

* ``fig3_2_scan.png``: the corridor scan (thesis fig. 3.2);
* ``fig3_3_split_merge_020.png``, ``fig3_4_split_merge_010.png``: split & merge at 0.20 m
  and 0.10 m (figs. 3.3, 3.4; thesis: 16 and 26 features);
* ``fig4_2_ransac.png``: RANSAC at 0.05 m and 20 points (fig. 4.2; thesis: 18 features);
* ``fig3_11_association.png``: the D&A association of two scans (fig. 3.11);
* ``fig5_3_8_walls.png``: the opposite, right and left walls of two scans (figs. 5.3-5.8);
* ``fig6_2_local_minimum.png``: a potential-field local minimum in the U-trap hall
  (fig. 6.2), with the planner of `planners.make("potential_field")`.

``counts.json`` holds the counts. The thesis counts "features" without saying whether a
feature is a segment or an end point, so both are given: split & merge vertices (the
polyline's points) and segments; RANSAC lines and their end points.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from corridor_env.geometry import Pose2D, Scan

THESIS_COUNTS = {"split_merge_0.20": 16, "split_merge_0.10": 26, "ransac_0.05_20": 18}
SCENARIO = "open_doors"


def _thesis_ransac() -> Any:
    """RANSAC as the thesis ran it: 0.05 m, 20 points, the line through the two random
    points, no cut at gaps."""
    from localizers.features import RansacParams

    return RansacParams(threshold=0.05, min_points=20, refit=False, max_gap=math.inf)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The command's options."""
    parser.add_argument("--out", default="results/thesis", help="folder for the figures")
    parser.add_argument("--quick", action="store_true",
                        help="a shorter potential-field episode (for tests)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the simulated scans")
    parser.add_argument("--check", type=Path, default=None, metavar="DIR",
                        help="re-run the experiments of DIR/counts.json (same seed and --quick) "
                             "and confirm identical counts, instead of writing figures")


def corridor_scans(seed: int, steps: int = 4) -> tuple[Scan, Scan, Pose2D, Pose2D, Pose2D]:
    """Two scans of the simulated corridor ``steps`` control steps apart while the robot
    turns a little (as in thesis figs. 3.7 and 3.9), their true poses and the laser mount."""
    import gymnasium

    import corridor_env  # noqa: F401  (registers the env)

    env = gymnasium.make("corridor_env/Corridor-v0", scenario=SCENARIO)
    try:
        _, info = env.reset(seed=seed, options={"start": (4.0, 0.0, 0.0)})
        first, first_pose = info["scan"], info["pose"]
        for _ in range(steps):
            _, _, _, _, info = env.step(np.array([0.25, 0.4], np.float32))
        mount = Pose2D(*env.unwrapped.laser.config.mount)
        return first, info["scan"], first_pose, info["pose"], mount
    finally:
        env.close()


def feature_counts(scan: Scan, seed: int) -> dict[str, Any]:
    """The thesis's feature counts for ``scan``, with its thresholds."""
    from localizers.features import (
        ransac_lines,
        scan_points,
        split_and_merge,
        split_merge_vertices,
    )

    pts, beams = scan_points(scan)
    out: dict[str, Any] = {"points": int(len(pts))}
    for threshold in (0.20, 0.10):
        key = f"split_merge_{threshold:.2f}"
        out[key] = {
            "vertices": int(sum(len(v) for v in split_merge_vertices(pts, threshold))),
            "segments": len(split_and_merge(pts, threshold, beams=beams)),
            "thesis": THESIS_COUNTS[key],
        }
    lines = ransac_lines(pts, np.random.default_rng(seed),
                         _thesis_ransac(), beams=beams)
    out["ransac_0.05_20"] = {"lines": len(lines), "end_points": 2 * len(lines),
                             "thesis": THESIS_COUNTS["ransac_0.05_20"]}
    return out


def _axes(title: str, frame: str = "robot"):
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 5))
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("x [m] (forward)" if frame == "robot" else "x [m]")
    ax.set_ylabel("y [m] (left, REP-103)" if frame == "robot" else "y [m]")
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    return fig, ax


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _draw_segments(ax, segments, **style) -> None:
    for s in segments:
        ax.plot([s.x0, s.x1], [s.y0, s.y1], **style)


def figure_scan(scan: Scan, path: Path) -> Path:
    from localizers.features import scan_points

    pts, _ = scan_points(scan)
    fig, ax = _axes(f"Simulated corridor scan ({SCENARIO}): {len(pts)} points "
                    f"(thesis fig. 3.2: 181)")
    ax.plot(pts[:, 0], pts[:, 1], ".", ms=3)
    ax.plot(0, 0, "k^")
    return _save(fig, path)


def figure_split_merge(scan: Scan, threshold: float, counts: dict[str, Any], path: Path) -> Path:
    from localizers.features import scan_points, split_and_merge, split_merge_vertices

    pts, beams = scan_points(scan)
    c = counts[f"split_merge_{threshold:.2f}"]
    fig, ax = _axes(f"Split & merge, threshold {threshold:.2f} m: {c['vertices']} vertices, "
                    f"{c['segments']} segments (thesis: {c['thesis']} features)")
    ax.plot(pts[:, 0], pts[:, 1], ".", ms=2, color="0.6")
    _draw_segments(ax, split_and_merge(pts, threshold, beams=beams), color="C3", lw=1.5)
    for v in split_merge_vertices(pts, threshold):
        ax.plot(pts[v, 0], pts[v, 1], "o", ms=4, mfc="none", color="C0")
    return _save(fig, path)


def figure_ransac(scan: Scan, seed: int, counts: dict[str, Any], path: Path) -> Path:
    from localizers.features import ransac_lines, scan_points

    pts, beams = scan_points(scan)
    lines = ransac_lines(pts, np.random.default_rng(seed),
                         _thesis_ransac(), beams=beams)
    c = counts["ransac_0.05_20"]
    fig, ax = _axes(f"RANSAC, 0.05 m and 20 points: {c['lines']} lines, {c['end_points']} "
                    f"end points (thesis fig. 4.2: {c['thesis']} features)")
    ax.plot(pts[:, 0], pts[:, 1], ".", ms=2, color="0.6")
    _draw_segments(ax, lines, color="C2", lw=2)
    return _save(fig, path)


def figure_association(first: Scan, second: Scan, path: Path) -> tuple[Path, dict[str, Any]]:
    """D&A between the split & merge maps (threshold 0.10 m, as in thesis 3.8)."""
    from localizers.association import AssociationParams, distance_angle
    from localizers.features import scan_points, split_and_merge

    maps = []
    for scan in (first, second):
        pts, beams = scan_points(scan)
        maps.append(split_and_merge(pts, 0.10, beams=beams, break_distance=0.5, refit=True,
                                    min_points=5))
    assoc = distance_angle(maps[0], maps[1], AssociationParams(max_offset=math.inf))
    fig, ax = _axes("D&A association (thesis fig. 3.11): first map blue, second orange;\n"
                    "reference pair purple, second pair green")
    _draw_segments(ax, maps[0], color="C0", lw=1)
    _draw_segments(ax, maps[1], color="C1", lw=1, ls="--")
    info: dict[str, Any] = {"segments": [len(maps[0]), len(maps[1])], "pairs": None}
    if assoc is not None:
        info["pairs"] = [list(p) for p in assoc.pairs]
        info["crossing"] = assoc.crossing
        for (i, j), colour in zip(assoc.pairs, ("purple", "green"), strict=True):
            _draw_segments(ax, [maps[0][i]], color=colour, lw=3)
            _draw_segments(ax, [maps[1][j]], color=colour, lw=3, ls="--")
    return _save(fig, path), info


def figure_walls(scans: tuple[Scan, Scan], poses: tuple[Pose2D, Pose2D], mount: Pose2D,
                 path: Path) -> tuple[Path, dict[str, Any]]:
    """The most appropriate walls of each category in two scans (thesis figs. 5.3-5.8)."""
    import matplotlib.pyplot as plt

    import localizers
    from localizers.features import scan_points

    loc = localizers.make("wall_distance", laser_mount=mount)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    colours = {"opposite": "C3", "left": "C2", "right": "C0"}
    info = {}
    for k, (ax, scan, pose) in enumerate(zip(axes, scans, poses, strict=True)):
        loc.reset(scan, pose)
        walls = loc.find_walls(scan, pose.compose(mount).theta)
        pts, _ = scan_points(scan)
        ax.plot(pts[:, 0], pts[:, 1], ".", ms=2, color="0.6")
        for category, wall in walls.items():
            ax.plot([wall.start[0], wall.end[0]], [wall.start[1], wall.end[1]], lw=3,
                    color=colours[category], label=f"{category}: {wall.distance:.2f} m")
        ax.set_title(f"Scan {k + 1}: walls found (thesis figs. 5.3-5.8)", fontsize=9)
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        info[f"scan_{k + 1}"] = {c: round(float(w.distance), 4) for c, w in walls.items()}
    return _save(fig, path), info


def figure_local_minimum(quick: bool, seed: int, path: Path) -> tuple[Path, dict[str, Any]]:
    """A potential-field episode in the U-trap hall, over the field's potential."""
    from corridor_env import scenarios
    from corridor_env.loop import run_episode
    from planners.potentials import combined_potential, repulsive_potential

    result = run_episode(scenario="u_trap", localizer="odometry", planner="potential_field",
                         seed=seed, max_steps=300 if quick else 600)
    segments = scenarios.load("u_trap").segments()
    # obstacle points every 0.1 m along the walls, for the potential map
    points = np.vstack([np.linspace(s[:2], s[2:], max(2, int(np.hypot(*(s[2:] - s[:2])) / 0.1)))
                        for s in segments])
    import planners

    p = planners.make("potential_field").params
    goal = np.asarray(result.goal, dtype=float)
    xs = np.linspace(0.2, 19.8, 99 if quick else 197)
    ys = np.linspace(-5.8, 5.8, 59 if quick else 117)
    potential = np.empty((len(ys), len(xs)))
    for iy, y in enumerate(ys):
        for ix, x in enumerate(xs):
            q = np.array([x, y])
            potential[iy, ix] = (combined_potential(q, goal, p.zeta, p.d_star)
                                 + repulsive_potential(q, points, p.eta, p.q_star, False))
    fig, ax = _axes(f"Potential field in the U trap (thesis fig. 6.2): stuck={result.stuck}\n"
                    f"{result.stuck_reason or 'no local minimum'}", frame="world")
    ax.contourf(xs, ys, np.minimum(potential, np.percentile(potential, 90)), levels=30,
                cmap="viridis", alpha=0.7)
    for s in segments:
        ax.plot([s[0], s[2]], [s[1], s[3]], "k-", lw=1)
    true = np.asarray(result.trace.true_pose)
    ax.plot(true[:, 0], true[:, 1], "r-", lw=2, label="robot path")
    ax.plot(*goal, "w*", ms=12, label="goal")
    ax.legend(fontsize=8)
    return _save(fig, path), {"stuck": bool(result.stuck), "reason": result.stuck_reason,
                              "steps": int(result.steps),
                              "final_position": [round(float(v), 3) for v in true[-1, :2]]}


def experiments(out: Path, seed: int, quick: bool) -> dict[str, Any]:
    """Draw every figure into ``out`` and return the counts (with the run's settings)."""
    import matplotlib

    matplotlib.use("Agg")
    out.mkdir(parents=True, exist_ok=True)
    first, second, first_pose, second_pose, mount = corridor_scans(seed)
    counts = feature_counts(first, seed)
    counts["config"] = {"seed": seed, "quick": quick}
    figure_scan(first, out / "fig3_2_scan.png")
    figure_split_merge(first, 0.20, counts, out / "fig3_3_split_merge_020.png")
    figure_split_merge(first, 0.10, counts, out / "fig3_4_split_merge_010.png")
    figure_ransac(first, seed, counts, out / "fig4_2_ransac.png")
    _, counts["association"] = figure_association(first, second, out / "fig3_11_association.png")
    _, counts["walls"] = figure_walls((first, second), (first_pose, second_pose), mount,
                                      out / "fig5_3_8_walls.png")
    _, counts["local_minimum"] = figure_local_minimum(quick, seed,
                                                      out / "fig6_2_local_minimum.png")
    return counts


def check(folder: Path) -> int:
    """Re-run the experiments recorded in ``folder/counts.json``; 0 when the counts agree."""
    import tempfile

    stored_path = folder / "counts.json"
    if not stored_path.is_file():
        raise ValueError(f"--check {folder}: no counts.json there")
    stored = json.loads(stored_path.read_text())
    config = stored.get("config")
    if not isinstance(config, dict) or not {"seed", "quick"} <= set(config):
        raise ValueError(f"{stored_path}: no 'config' with 'seed' and 'quick'")
    with tempfile.TemporaryDirectory() as tmp:
        fresh = json.loads(json.dumps(experiments(Path(tmp), int(config["seed"]),
                                                  bool(config["quick"]))))
    differing = sorted(k for k in set(stored) | set(fresh) if stored.get(k) != fresh.get(k))
    if differing:
        print(f"thesis --check {folder}: different [{', '.join(differing)}]")
        return 1
    print(f"thesis --check {folder}: identical ({len(stored)} entries)")
    return 0


def run(args: argparse.Namespace) -> int:
    """Write the figures and ``counts.json``; print the counts beside the thesis's."""
    if args.check is not None:
        return check(Path(args.check))
    out = Path(args.out)
    counts = experiments(out, args.seed, args.quick)
    (out / "counts.json").write_text(json.dumps(counts, indent=1) + "\n")
    print(f"Feature counts on the simulated '{SCENARIO}' corridor scan ({counts['points']} points)")
    print(f"{'method':<28}{'measured':>24}{'thesis':>8}")
    for t in ("0.20", "0.10"):
        c = counts[f"split_merge_{t}"]
        measured = f"{c['vertices']} vert / {c['segments']} seg"
        print(f"{'split & merge ' + t + ' m':<28}{measured:>24}{c['thesis']:>8}")
    c = counts["ransac_0.05_20"]
    print(f"{'RANSAC 0.05 m, 20 points':<28}"
          f"{str(c['lines']) + ' lines / ' + str(c['end_points']) + ' ends':>24}{c['thesis']:>8}")
    print(f"D&A pairs: {counts['association']['pairs']}; walls: {counts['walls']}")
    print(f"potential field: {counts['local_minimum']}")
    print(f"figures in {out}")
    return 0
