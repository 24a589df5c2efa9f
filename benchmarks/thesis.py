"""``python -m benchmarks thesis``: the thesis's experiments on its corridor, with its settings.

The scans come from the ``itu_corridor`` scenario, a model of the corridor of the Control
and Automation Department the thesis scanned (doors set into both walls, wall pillars,
furniture, an open office; figs. 3.2, 3.7, 4.1). Every experiment runs the ``"thesis"``
profile of its method (`localizers.make(name, profile="thesis")`): its thresholds, laser
only. Figures (PNG, in ``--out``; axes in metres, equal aspect, framed on the data):

* ``fig3_2_scan.png``: the corridor scan (thesis fig. 3.2);
* ``fig3_3_split_merge_020.png``, ``fig3_4_split_merge_010.png``: split & merge, one
  connected polyline, at 0.20 m and 0.10 m (figs. 3.3, 3.4; thesis: 16 and 26 features);
* ``fig4_2_ransac.png``: RANSAC at 0.05 m with its stopping number 20 (fig. 4.2; thesis: 18
  features);
* ``fig3_11_association.png``: the D&A association of two scans, the robot turned a little
  between them (figs. 3.7-3.11; split & merge at 0.10 m, delta_L = 1 cm, random reference);
* ``fig5_3_8_walls.png``: the opposite, right and left walls of two scans (figs. 5.3-5.8),
  found at the method's own estimated heading (no odometry);
* ``fig6_2_local_minimum.png``: a potential-field local minimum in the U-trap hall (fig.
  6.2): the potential of the planner's own settings and of the points of the scan it was
  following when it stopped, with a colour bar.

A "feature" in the thesis is a point (its scan of 181 points is "181 features"): split &
merge features are the polyline's vertices, RANSAC features the lines' end points (step 8).
``thesis.json`` holds ``{"experiments": {name: {"measured", "thesis", ...}}, ...}``.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from corridor_env.geometry import Pose2D, Scan

THESIS_COUNTS = {"split_merge_0.20": 16, "split_merge_0.10": 26, "ransac": 18}
SCENARIO = "itu_corridor"
START = (1.0, 0.0, 0.0)
RANSAC_RUNS = 20
TOLERANCE = 0.30
"""The goal: each measured count within +/-30 % of the thesis's."""


def _thesis_ransac() -> Any:
    """RANSAC as the thesis profile of method 2 runs it."""
    import localizers

    return localizers.make("ransac_ga", profile="thesis").params.ransac


def _ransac_seeds(seed: int) -> list[int]:
    """RANSAC is random (thesis 4.3: "its results for a specific scan data can change"):
    its count is the median over `RANSAC_RUNS` seeded runs."""
    return [seed * RANSAC_RUNS + k for k in range(RANSAC_RUNS)]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The command's options."""
    parser.add_argument("--out", default="results/thesis", help="folder for the figures")
    parser.add_argument("--quick", action="store_true",
                        help="a shorter potential-field episode (for tests)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the simulated scans")
    parser.add_argument("--check", type=Path, default=None, metavar="DIR",
                        help="re-run the experiments of DIR/counts.json (same seed and --quick) "
                             "and confirm identical counts, instead of writing figures")


def corridor_scans(seed: int, steps: int = 3) -> tuple[Scan, Scan, Pose2D, Pose2D, Pose2D]:
    """Two scans of the corridor ``steps`` control steps apart while the robot turns a
    little on the spot ("the orientation of the robot is slightly changed", thesis 3.8),
    their true poses and the laser mount."""
    import gymnasium

    import corridor_env  # noqa: F401  (registers the env)

    env = gymnasium.make("corridor_env/Corridor-v0", scenario=SCENARIO)
    try:
        _, info = env.reset(seed=seed, options={"start": START})
        first, first_pose = info["scan"], info["pose"]
        for _ in range(steps):
            _, _, _, _, info = env.step(np.array([-0.1, 0.1], np.float32))
        mount = Pose2D(*env.unwrapped.laser.config.mount)
        return first, info["scan"], first_pose, info["pose"], mount
    finally:
        env.close()


def feature_counts(scan: Scan, seed: int) -> dict[str, Any]:
    """The thesis's feature counts for ``scan`` with its thresholds: ``{experiment:
    {"measured", "thesis", "unit", ...}}``."""
    from localizers.features import ransac_lines, scan_points, split_merge_vertices

    pts, beams = scan_points(scan)
    out: dict[str, Any] = {}
    for threshold in (0.20, 0.10):
        key = f"split_merge_{threshold:.2f}"
        vertices = split_merge_vertices(pts, threshold)  # one connected polyline
        n = int(sum(len(v) for v in vertices))
        out[key] = {"measured": n, "thesis": THESIS_COUNTS[key], "unit": "vertices",
                    "segments": n - len(vertices), "points": int(len(pts))}
    runs = [2 * len(ransac_lines(pts, np.random.default_rng(s), _thesis_ransac(), beams=beams))
            for s in _ransac_seeds(seed)]
    median = int(np.median(runs))
    out["ransac"] = {"measured": median, "thesis": THESIS_COUNTS["ransac"],
                     "unit": "end points", "lines": median // 2, "points": int(len(pts)),
                     "statistic": f"median of {len(runs)} RANSAC runs", "runs": runs}
    for entry in out.values():
        entry["within_30_percent"] = bool(abs(entry["measured"] - entry["thesis"])
                                          <= TOLERANCE * entry["thesis"])
    return out


def _axes(title: str, frame: str = "robot", size: tuple[float, float] = (10.0, 3.6)):
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=size)
    ax.set_title(title, fontsize=9)
    ax.set_xlabel("x [m] (forward)" if frame == "robot" else "x [m]")
    ax.set_ylabel("y [m] (left)" if frame == "robot" else "y [m]")
    ax.grid(alpha=0.3)
    return fig, ax


def _frame(ax, points: np.ndarray, margin: float = 0.3) -> None:
    """Equal aspect, the view framed on ``points`` (N, 2) [m] plus ``margin``."""
    lo, hi = points.min(axis=0) - margin, points.max(axis=0) + margin
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect("equal", adjustable="box")


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def _draw_segments(ax, segments, **style) -> None:
    for k, s in enumerate(segments):
        ax.plot([s.x0, s.x1], [s.y0, s.y1], **(style if k == 0 else
                                                {**style, "label": None}))


def _scan_xy(scan: Scan) -> np.ndarray:
    from localizers.features import scan_points

    return np.vstack([scan_points(scan)[0], [[0.0, 0.0]]])  # the scanner at the origin


def figure_scan(scan: Scan, path: Path) -> Path:
    from localizers.features import scan_points

    pts, _ = scan_points(scan)
    fig, ax = _axes(f"Corridor scan ({SCENARIO}): {len(pts)} points (thesis fig. 3.2: 181)")
    ax.plot(pts[:, 0], pts[:, 1], ".", ms=3, label="laser points")
    ax.plot(0, 0, "k^", label="LMS 200")
    ax.legend(fontsize=8, loc="upper right")
    _frame(ax, _scan_xy(scan))
    return _save(fig, path)


def figure_split_merge(scan: Scan, threshold: float, counts: dict[str, Any], path: Path) -> Path:
    from localizers.features import scan_points, split_and_merge, split_merge_vertices

    pts, beams = scan_points(scan)
    c = counts[f"split_merge_{threshold:.2f}"]
    fig, ax = _axes(f"Split & merge, threshold {threshold:.2f} m (one connected polyline): "
                    f"{c['measured']} vertices, {c['segments']} segments "
                    f"(thesis fig. {'3.3' if threshold > 0.15 else '3.4'}: {c['thesis']})")
    ax.plot(pts[:, 0], pts[:, 1], ".", ms=2, color="0.6", label="laser points")
    _draw_segments(ax, split_and_merge(pts, threshold, beams=beams), color="C3", lw=1.5,
                   label="segments")
    for v in split_merge_vertices(pts, threshold):
        ax.plot(pts[v, 0], pts[v, 1], "o", ms=4, mfc="none", color="C0", label="vertices")
    ax.legend(fontsize=8, loc="upper right")
    _frame(ax, _scan_xy(scan))
    return _save(fig, path)


def figure_ransac(scan: Scan, seed: int, counts: dict[str, Any], path: Path) -> Path:
    from localizers.features import ransac_lines, scan_points

    pts, beams = scan_points(scan)
    c = counts["ransac"]
    run = _ransac_seeds(seed)[c["runs"].index(min(c["runs"], key=lambda n: abs(n - c["measured"])))]
    lines = ransac_lines(pts, np.random.default_rng(run), _thesis_ransac(), beams=beams)
    fig, ax = _axes(f"RANSAC, 0.05 m, first passing line, stop below 20 points: {len(lines)} "
                    f"lines (a run of the median count {c['measured']} end points of "
                    f"{len(c['runs'])}; thesis fig. 4.2: {c['thesis']})")
    ax.plot(pts[:, 0], pts[:, 1], ".", ms=2, color="0.6", label="laser points")
    _draw_segments(ax, lines, color="C2", lw=2, label="lines")
    ends = np.array([[v for s in lines for v in ((s.x0, s.y0), (s.x1, s.y1))]]).reshape(-1, 2)
    if len(ends):
        ax.plot(ends[:, 0], ends[:, 1], "o", ms=4, mfc="none", color="C0", label="end points")
    ax.legend(fontsize=8, loc="upper right")
    _frame(ax, _scan_xy(scan))
    return _save(fig, path)


def figure_association(first: Scan, second: Scan, seed: int, path: Path
                       ) -> tuple[Path, dict[str, Any]]:
    """D&A between the thesis's split & merge maps (3.8: threshold 0.10 m, delta_L 1 cm,
    the reference drawn at random), and the motion MSAC finds from the matched lines."""
    import localizers
    from localizers.association import distance_angle
    from localizers.features import scan_points

    loc = localizers.make("split_merge", profile="thesis", seed=seed)
    maps = [loc._extract(*scan_points(scan)) for scan in (first, second)]
    assoc = distance_angle(maps[0], maps[1], loc.params.association, Pose2D(),
                           np.random.default_rng(seed))
    loc.reset(first)
    est = loc.update(second)
    fig, ax = _axes("D&A association (thesis fig. 3.11): first map blue, second orange; "
                    "reference pair purple, second pair green")
    _draw_segments(ax, maps[0], color="C0", lw=1, label="first local map")
    _draw_segments(ax, maps[1], color="C1", lw=1, ls="--", label="second local map")
    info: dict[str, Any] = {"segments": [len(maps[0]), len(maps[1])], "pairs": None,
                            "ok": bool(est.ok), "reason": est.reason,
                            "motion": [round(v, 4) for v in est.pose.as_array().tolist()]}
    if assoc is not None:
        info["pairs"] = [list(p) for p in assoc.pairs]
        for (i, j), colour in zip(assoc.pairs, ("purple", "green"), strict=True):
            _draw_segments(ax, [maps[0][i]], color=colour, lw=3)
            _draw_segments(ax, [maps[1][j]], color=colour, lw=3, ls="--")
    ax.legend(fontsize=8, loc="upper right")
    _frame(ax, np.vstack([_scan_xy(first), _scan_xy(second)]))
    return _save(fig, path), info


def figure_walls(scans: tuple[Scan, Scan], poses: tuple[Pose2D, Pose2D], mount: Pose2D,
                 path: Path) -> tuple[Path, dict[str, Any]]:
    """The most appropriate walls of each category in two scans (thesis figs. 5.3-5.8), as
    the thesis profile finds them: the first at the start heading, the second at the
    heading the method itself estimates from the first (no odometry)."""
    import matplotlib.pyplot as plt

    import localizers
    from localizers.features import scan_points

    loc = localizers.make("wall_distance", profile="thesis", laser_mount=mount)
    loc.reset(scans[0], poses[0])
    est = loc.update(scans[1])
    headings = (poses[0].compose(mount).theta, est.pose.compose(mount).theta)
    fig, axes = plt.subplots(2, 1, figsize=(10, 5.2))
    colours = {"opposite": "C3", "left": "C2", "right": "C0"}
    info: dict[str, Any] = {"estimated_heading_rad": round(float(headings[1]), 4),
                            "true_heading_rad": round(float(poses[1].compose(mount).theta), 4)}
    for k, (ax, scan, heading) in enumerate(zip(axes, scans, headings, strict=True)):
        walls = loc.find_walls(scan, heading)
        pts, _ = scan_points(scan)
        ax.plot(pts[:, 0], pts[:, 1], ".", ms=2, color="0.6", label="laser points")
        for category, wall in walls.items():
            ax.plot([wall.start[0], wall.end[0]], [wall.start[1], wall.end[1]], lw=3,
                    color=colours[category], label=f"{category}: {wall.distance:.2f} m")
        ax.set_title(f"Scan {k + 1}: walls found at the estimated heading "
                     f"{math.degrees(heading):.1f} deg (thesis figs. 5.3-5.8)", fontsize=9)
        ax.set_xlabel("x [m] (forward)")
        ax.set_ylabel("y [m] (left)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="upper right")
        _frame(ax, _scan_xy(scan))
        info[f"scan_{k + 1}"] = {c: round(float(w.distance), 4) for c, w in walls.items()}
    return _save(fig, path), info


def figure_local_minimum(quick: bool, seed: int, path: Path) -> tuple[Path, dict[str, Any]]:
    """A potential-field episode in the U-trap hall over the field the planner followed:
    its attraction and repulsion (its own settings: `planners.make("potential_field")`)
    from the points of the scan it saw at its last step."""
    import planners
    from corridor_env import scenarios
    from corridor_env.loop import run_episode
    from planners.potentials import (
        combined_potential,
        conical_potential,
        quadratic_potential,
        repulsive_potential,
    )
    from planners.scan_points import ScanProjector

    result = run_episode(scenario="u_trap", localizer="odometry", planner="potential_field",
                         seed=seed, max_steps=300 if quick else 600)
    p = planners.make("potential_field").params
    tr = result.trace
    sensor = Pose2D.from_array(tr.estimate[-1]).compose(Pose2D(*result.laser_mount))
    points = ScanProjector()(tr.scan(len(tr.time) - 1), sensor)
    goal = np.asarray(result.goal, dtype=float)
    nearest = p.repulsion == "nearest"
    attraction = {"combined": lambda q: combined_potential(q, goal, p.zeta, p.d_star),
                  "conical": lambda q: conical_potential(q, goal, p.zeta),
                  "quadratic": lambda q: quadratic_potential(q, goal, p.zeta)}[p.attraction]
    segments = scenarios.load("u_trap").segments()
    corners = np.vstack([segments[:, :2], segments[:, 2:]])
    lo, hi = corners.min(axis=0), corners.max(axis=0)
    xs = np.linspace(lo[0], hi[0], 100 if quick else 200)
    ys = np.linspace(lo[1], hi[1], 60 if quick else 120)
    potential = np.empty((len(ys), len(xs)))
    for iy, y in enumerate(ys):
        for ix, x in enumerate(xs):
            q = np.array([x, y])
            potential[iy, ix] = attraction(q) + repulsive_potential(
                q, points, p.eta, p.q_star, nearest, p.robot_radius)
    fig, ax = _axes(f"Potential field in the U trap (thesis fig. 6.2): stuck={result.stuck}; "
                    f"{result.stuck_reason or 'no local minimum'}\n{p.attraction} attraction "
                    f"(zeta {p.zeta}, d* {p.d_star} m), repulsion of the last scan's points "
                    f"(eta {p.eta}, Q* {p.q_star} m, {p.repulsion})", frame="world",
                    size=(10, 6))
    top = float(np.percentile(potential, 95))
    mesh = ax.pcolormesh(xs, ys, np.minimum(potential, top), cmap="viridis", shading="auto")
    fig.colorbar(mesh, ax=ax, label=f"potential U [m^2/s] (clipped at {top:.1f})", shrink=0.8)
    for s in segments:
        ax.plot([s[0], s[2]], [s[1], s[3]], "k-", lw=1)
    ax.plot(points[:, 0], points[:, 1], ".", ms=2, color="w", label="last scan's points")
    true = np.asarray(tr.true_pose)
    ax.plot(true[:, 0], true[:, 1], "r-", lw=2, label="robot path")
    ax.plot(*goal, "w*", ms=12, label="goal")
    ax.legend(fontsize=8, loc="upper left")
    _frame(ax, corners, margin=0.1)
    return _save(fig, path), {"stuck": bool(result.stuck), "reason": result.stuck_reason,
                              "steps": int(result.steps),
                              "final_position": [round(float(v), 3) for v in true[-1, :2]]}


def experiments(out: Path, seed: int, quick: bool) -> dict[str, Any]:
    """Draw every figure into ``out`` and return the record: the counts, the D&A, walls and
    potential-field results, and the run's settings."""
    import matplotlib

    matplotlib.use("Agg")
    out.mkdir(parents=True, exist_ok=True)
    first, second, first_pose, second_pose, mount = corridor_scans(seed)
    counts = feature_counts(first, seed)
    record: dict[str, Any] = {"experiments": counts, "scenario": SCENARIO,
                              "config": {"seed": seed, "quick": quick}}
    figure_scan(first, out / "fig3_2_scan.png")
    figure_split_merge(first, 0.20, counts, out / "fig3_3_split_merge_020.png")
    figure_split_merge(first, 0.10, counts, out / "fig3_4_split_merge_010.png")
    figure_ransac(first, seed, counts, out / "fig4_2_ransac.png")
    _, record["association"] = figure_association(first, second, seed,
                                                  out / "fig3_11_association.png")
    _, record["walls"] = figure_walls((first, second), (first_pose, second_pose), mount,
                                      out / "fig5_3_8_walls.png")
    _, record["local_minimum"] = figure_local_minimum(quick, seed,
                                                      out / "fig6_2_local_minimum.png")
    return record


def check(folder: Path) -> int:
    """Re-run the experiments recorded in ``folder/thesis.json``; 0 when the results agree."""
    import tempfile

    stored_path = folder / "thesis.json"
    if not stored_path.is_file():
        raise ValueError(f"--check {folder}: no thesis.json there")
    stored = json.loads(stored_path.read_text())
    config = stored.get("config")
    if not isinstance(config, dict) or not {"seed", "quick"} <= set(config):
        raise ValueError(f"{stored_path}: no 'config' with 'seed' and 'quick'")
    with tempfile.TemporaryDirectory() as tmp:
        fresh = json.loads(json.dumps(experiments(Path(tmp), int(config["seed"]),
                                                  bool(config["quick"]))))
    differing = sorted(k for k in set(stored) | set(fresh) if stored.get(k) != fresh.get(k))
    differing += sorted(f"experiments.{k}" for k in set(stored.get("experiments", {}))
                        | set(fresh["experiments"])
                        if stored.get("experiments", {}).get(k) != fresh["experiments"].get(k))
    if differing:
        print(f"thesis --check {folder}: different [{', '.join(differing)}]")
        return 1
    print(f"thesis --check {folder}: identical ({len(stored)} entries)")
    return 0


def run(args: argparse.Namespace) -> int:
    """Write the figures and ``thesis.json``; print the counts beside the thesis's."""
    if args.check is not None:
        return check(Path(args.check))
    out = Path(args.out)
    record = experiments(out, args.seed, args.quick)
    (out / "thesis.json").write_text(json.dumps(record, indent=1) + "\n")
    counts = record["experiments"]
    points = counts["split_merge_0.20"]["points"]
    print(f"Feature counts on the '{SCENARIO}' corridor scan ({points} points), thesis profile")
    print(f"{'experiment':<22}{'unit':<12}{'measured':>9}{'thesis':>8}  within +/-30 %")
    for name, c in counts.items():
        print(f"{name:<22}{c['unit']:<12}{c['measured']:>9}{c['thesis']:>8}  "
              f"{'yes' if c['within_30_percent'] else 'no'}")
    a = record["association"]
    print(f"D&A (split & merge 0.10 m, delta_L 1 cm): pairs {a['pairs']}, "
          f"{'motion ' + str(a['motion']) if a['ok'] else a['reason']}")
    print(f"walls: {record['walls']}")
    print(f"potential field: {record['local_minimum']}")
    print(f"figures in {out}")
    return 0
