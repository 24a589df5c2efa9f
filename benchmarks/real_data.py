"""Replay a recorded CARMEN log through every localizer and score it on ground-truth
relations (Kuemmerle et al. 2009, "On Measuring the Accuracy of SLAM Algorithms").

Each localizer sees the log's scans in time order with the odometry increments between
them (from the odometry stored in each laser message) and its estimates are chained into
a pose at every scan. The table gives the translational [m] and rotational [deg] relation
errors over all relations and over those at most 10 s apart (local accuracy, free of the
drift that long loop-closing relations measure), beside raw odometry and the paper's rows.
A SLAM-type localizer (one that declares ``revises_past``, e.g. ``icp_graph``) is scored
on its final trajectory (``refined_trajectory()``), as the paper scores SLAM output; its
online estimates' score is shown beside it ("online"), with the count of loop closures it
accepted, and the map its final trajectory makes (log-odds occupancy grid, 5 cm) is written
as ``OUT/maps/<log>_<localizer>/map.yaml`` + ``map.pgm`` (ROS map_server) with a picture
``map_picture.png``.

Data: ``--dataset NAME`` (default ``intel``) takes a registered Freiburg SLAM-benchmark
log and its relations (``intel``, ``aces``, ``fr079``, ``mit-csail``, ``mit-killian``; see
`benchmarks.datasets`) from a local mirror (``$CORRIDOR_ENV_DATA/<name>/`` or
``../shared/data/real/<name>/``), the user's cache, or a download with pooch checked by
sha256; offline with none of them, one line says what to download and where to put it.
``--log FILE --relations FILE`` scores any CARMEN log instead, and ``--bag PATH
--relations FILE`` a ROS 1 or ROS 2 bag (`hardware.bags`): scans from ``--scan-topic``,
odometry from ``--odom-topic`` (nav_msgs/Odometry) or, without it, from the TF
``--odom-frame`` -> ``--base-frame``. The logs and relations come
from the Freiburg SLAM-evaluation collection (CC BY); cite Kuemmerle et al. 2009 and the
recording's authors when using them.

A localizer is named as in ``localizers.available()``, optionally with parameters:
``icp:submap_scans=20,keyframe_distance_m=0.1`` (values are Python literals).
"""

from __future__ import annotations

import argparse
import math
import re
import time
from dataclasses import asdict, fields, is_dataclass
from pathlib import Path
from typing import Any

import numpy as np

import localizers
from benchmarks.datasets import DATASETS, dataset, locate
from benchmarks.localizer_specs import parse_spec, resolve, with_profiles
from benchmarks.options import add_common_arguments, common_options
from benchmarks.records import sha256_file, write_json_atomic
from benchmarks.relations import SHORT_GAP_S, score_relations
from benchmarks.report import Column, format_table
from benchmarks.sweep import run_check, run_sweep
from corridor_env.geometry import Pose2D
from corridor_env.mapfile import write_map
from corridor_env.platform import ReplayPlatform
from hardware.bags import add_bag_arguments, bag_options, read_log
from hardware.logs import CarmenLog, LaserMessages, Relations, read_relations, scan_of
from hardware.platforms import log_mount
from localizers.map import save_map_picture
from localizers.mapping import build_map

__all__ = ["add_arguments", "run", "replay_task", "replay_localizer", "parse_spec",
           "PAPER_ROWS", "PAPER_ROWS_BY_DATASET", "ICP_VARIANTS", "data_paths"]

ICP_VARIANTS = (
    "icp:submap_scans=1,keyframe_distance_m=0.0,keyframe_angle_rad=0.0",
    "icp:submap_scans=20,keyframe_distance_m=0.1,keyframe_angle_rad=0.05",
    "icp:reference='map',keyframe_distance_m=0.1,keyframe_angle_rad=0.05,map_spacing_m=0.15",
)
"""ICP configurations replayed beside the registered localizers by default: plain
scan-to-scan (the practitioner's baseline), scan-to-submap (the last 20 keyframes) and
scan-to-map (a persistent point map)."""

QUICK_SCANS = 2500
"""Scans replayed with ``--quick``: the first ~8 minutes of the Intel log, 401 relations,
84 of them over 10 s apart (the first loop closures), so drift already shows."""

PAPER_ROWS = (
    ("paper: scan matching", 0.220, 0.296),
    ("paper: RBPF (50 particles)", 0.070, None),
    ("paper: graph mapping", 0.031, None),
)
"""Kuemmerle et al. 2009, Intel, absolute translational error [m] (mean, std) as
reproduced in design section 7."""

PAPER_ROWS_BY_DATASET = {
    "intel": PAPER_ROWS,
    "aces": (("paper: scan matching", 0.173, 0.614), ("paper: RBPF (50 particles)", 0.060, None),
             ("paper: graph mapping", 0.044, None)),
    "fr079": (("paper: scan matching", 0.258, 0.427), ("paper: RBPF (50 particles)", 0.061, None),
              ("paper: graph mapping", 0.056, None)),
}
"""The paper's rows per registered dataset (design section 7); none for the others."""


def replay_localizer(localizer: localizers.Localizer, laser: LaserMessages, odom: np.ndarray,
                     mount: Pose2D = Pose2D(),
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """Feed every scan of ``laser`` (a laser at ``mount`` on the robot) with the
    increments of ``odom`` (N, 3) to ``localizer`` through the closed loop, open loop
    (`corridor_env.loop.run_on` on a `ReplayPlatform`); return the online poses (N, 3)
    (starting at the first odometry pose), the ok flags (N-1,), the update times (N-1,)
    [s] and, for a localizer that refines its past (a SLAM method with
    ``refined_trajectory()``), its final trajectory (N, 3), else None."""
    from corridor_env.loop import run_on  # lazy: the loop imports the planners

    platform = ReplayPlatform([scan_of(laser, i) for i in range(len(laser))], odom,
                              laser.stamp, mount=mount)
    res = run_on(platform, localizer_object=localizer, planner=None)
    tr = res.trace
    return tr.estimate, tr.localizer_ok[1:], tr.stage_time[1:, 0], res.refined


def _load(config: dict[str, Any]) -> tuple[CarmenLog, Relations]:
    log = read_log(config["log"], config.get("bag"))
    relations = read_relations(config["relations"])
    scans = config.get("scans")
    if scans is not None:
        stop = log.laser.stamp[min(int(scans), len(log.laser)) - 1]
        log = log.between(-math.inf, stop)
        relations = relations.between(-math.inf, stop)
    return log, relations


def replay_task(config: dict[str, Any], root: str) -> dict[str, Any]:
    """Config: ``log``, ``relations`` (paths; their sha256 in ``log_sha256`` and
    ``relations_sha256`` key the record), ``localizer`` (a row name, see
    `benchmarks.localizer_specs`;
    ``"raw odometry"`` scores the log's odometry itself), ``scans`` (first N scans, or
    None for all)."""
    log, relations = _load(config)
    odom = log.laser.odom_pose
    start = time.perf_counter()
    refined = None
    loops: list[dict[str, Any]] = []
    if config["localizer"] == "raw odometry":
        poses, ok, elapsed = odom, np.ones(len(log.laser) - 1, dtype=bool), np.zeros(0)
    else:
        name, params = resolve(config["localizer"])
        try:
            mount = log_mount(log)
            kind = localizers.registry.get(name).Params
            if is_dataclass(kind) and "laser_mount" in {f.name for f in fields(kind)}:
                params.setdefault("laser_mount", mount)  # the loop's one mount convention
            localizer = localizers.make(name, **params)
            poses, ok, elapsed, refined = replay_localizer(localizer, log.laser, odom, mount)
            if localizer.revises_past:
                loops = [asdict(c) for c in localizer.loop_closures()]
        except Exception as exc:  # reported in the table, not fatal to it (its record stays:
            # delete <out>/records/<key>.json to retry after a fix)
            return {"error": f"{type(exc).__name__}: {exc}", "scans": len(log.laser),
                    "relations": len(relations)}
    total = time.perf_counter() - start
    online = score_relations(log.laser.stamp, poses, relations)
    score = online if refined is None else score_relations(log.laser.stamp, refined, relations)
    poses = poses if refined is None else refined
    map_files = None
    if refined is not None:
        map_files = _write_map(Path(root) / "maps" / _slug(Path(config["log"]).stem,
                                                           config["localizer"]),
                               log, refined, log_mount(log))
    step = max(1, len(poses) // 2000)
    timing = {"total_s": total}
    if elapsed.size:
        timing |= {"update_median_s": float(np.median(elapsed)),
                   "update_p99_s": float(np.percentile(elapsed, 99))}
    return {
        "score": score.as_dict(),
        "refined": refined is not None,
        "online_score": online.as_dict(),
        "loop_closures": loops,
        "map": map_files,
        "scans": len(log.laser),
        "relations": len(relations),
        "ok_false_share": float(1.0 - ok.mean()) if ok.size else 0.0,
        "trajectory": poses[::step].tolist(),
        "timing": timing,
    }


def _slug(*parts: str) -> str:
    """A file name from ``parts`` (letters, digits, ``.``, ``-``, ``_`` kept)."""
    return "_".join(re.sub(r"[^A-Za-z0-9.\-]+", "_", p).strip("_") for p in parts)


def _write_map(folder: Path, log: CarmenLog, poses: np.ndarray, mount: Pose2D,
               ) -> dict[str, str]:
    """The occupancy grid of ``log``'s scans at ``poses`` (a SLAM method's final
    trajectory) as a map_server map and a picture in ``folder``; their paths."""
    laser = log.laser
    grid = build_map(poses, [scan_of(laser, i) for i in range(len(laser))], mount)
    files = {"yaml": str(write_map(grid, folder / "map.yaml", overwrite=True))}
    try:
        files["picture"] = str(save_map_picture(grid, folder / "map_picture.png", poses,
                                                f"{Path(log.source).name}: {folder.name}"))
    except ImportError:  # matplotlib is an extra: the map itself is written without it
        pass
    return files


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser, "real")
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--dataset", choices=tuple(DATASETS), default=None,
                        help="a registered public log with its relations, from the mirror "
                             "($CORRIDOR_ENV_DATA or ../shared/data/real), the cache or a "
                             "download (default: intel, when no --log is given)")
    source.add_argument("--log", type=Path, default=None,
                        help="a CARMEN log to replay instead (needs --relations)")
    source.add_argument("--bag", type=Path, default=None,
                        help="a ROS 1 (*.bag) or ROS 2 (folder; sqlite3 or mcap) bag to replay "
                             "instead (needs --relations); see --scan-topic, --odom-topic")
    add_bag_arguments(parser)
    parser.add_argument("--relations", type=Path, default=None,
                        help="ground-truth relations file (default: the dataset's)")
    parser.add_argument("--localizers", nargs="+", default=None, metavar="SPEC",
                        help="localizers to replay, 'name' or 'name:key=value,...' (default: "
                             "every registered one, the thesis methods as 'NAME thesis (laser "
                             "only)' and 'NAME fused', plus " + " and ".join(ICP_VARIANTS) + ")")
    parser.add_argument("--scans", type=int, default=None, metavar="N",
                        help=f"replay only the first N scans (--quick: {QUICK_SCANS})")


def _fmt_pm(mean: float, std: float, scale: float = 1.0, digits: int = 3) -> str:
    if mean is None or not math.isfinite(mean):
        return "-"
    return f"{mean * scale:.{digits}f} +/- {std * scale:.{digits}f}"


def _row(label: str, record: dict[str, Any]) -> dict[str, Any]:
    r, t = record["result"], record.get("timing") or {}
    if "error" in r:
        return {"localizer": label, "trans": f"failed: {r['error']}"}
    s = r["score"]
    median = t.get("update_median_s")
    p99 = t.get("update_p99_s")
    online = r["online_score"]["trans_m"]
    return {
        "localizer": label + (" (refined)" if r["refined"] else ""),
        "trans": _fmt_pm(s["trans_m"]["mean"], s["trans_m"]["std"]),
        "online": f"{online['mean']:.3f}",
        "max": f"{s['trans_m']['max']:.2f}",
        "rot": _fmt_pm(s["rot_deg"]["mean"], s["rot_deg"]["std"], digits=2),
        "short": _fmt_pm(s["trans_m_short"]["mean"], s["trans_m_short"]["std"], 100.0, 2),
        "rot_short": _fmt_pm(s["rot_deg_short"]["mean"], s["rot_deg_short"]["std"], digits=2),
        "ok_false": f"{100.0 * r['ok_false_share']:.1f}%",
        "loops": str(len(r.get("loop_closures", []))) if r["refined"] else None,
        "median_ms": None if median is None else f"{median * 1e3:.3f}",
        "p99_ms": None if p99 is None else f"{p99 * 1e3:.2f}",
    }


COLUMNS = (
    Column("localizer", "localizer"),
    Column("trans all [m]", "trans"),
    Column("online [m]", "online"),
    Column("max [m]", "max"),
    Column("rot all [deg]", "rot"),
    Column(f"trans <={SHORT_GAP_S:.0f}s [cm]", "short"),
    Column(f"rot <={SHORT_GAP_S:.0f}s [deg]", "rot_short"),
    Column("ok=False", "ok_false"),
    Column("loops", "loops"),
    Column("update med [ms]", "median_ms"),
    Column("p99 [ms]", "p99_ms"),
)


def _summary(record: dict[str, Any]) -> dict[str, Any]:
    r = record["result"]
    if "error" in r:
        return {"key": record["key"], "error": r["error"]}
    return {"key": record["key"], **r["score"], "refined": r["refined"],
            "online": r["online_score"], "ok_false_share": r["ok_false_share"],
            "loop_closures": len(r.get("loop_closures", [])),
            "timing": record.get("timing")}


def _plot(path: Path, records: list[dict[str, Any]]) -> None:
    from matplotlib.figure import Figure

    fig = Figure(figsize=(8, 8), layout="constrained")
    ax = fig.add_subplot()
    for rec in records:
        if "trajectory" not in rec["result"]:
            continue
        xy = np.asarray(rec["result"]["trajectory"])
        ax.plot(xy[:, 0], xy[:, 1], linewidth=0.8, label=rec["config"]["localizer"])
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("estimated trajectories (odometry frame)")
    ax.legend(loc="best", fontsize="x-small")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)


def _check_inputs(log_path: Path, relations_path: Path, bag: dict[str, Any] | None = None
                  ) -> None:
    """Read the log and the relations once before any work, so that a corrupt or empty
    file fails at once with one line naming it (and the line)."""
    log = read_log(log_path, bag)
    if len(log.laser) < 2:
        raise ValueError(f"--log {log_path}: {len(log.laser)} laser scans; a replay needs 2 or more")
    read_relations(relations_path)


def data_paths(args: argparse.Namespace) -> tuple[Path, Path, tuple]:
    """The log and relations to score and the paper's rows to print beside them:
    ``--log`` (with the Intel rows, the log this benchmark was built on) or the
    ``--dataset`` (default ``intel``), located or fetched (`benchmarks.datasets.locate`);
    ``--relations`` overrides the dataset's. One-line ValueErrors name what is missing."""
    if args.log is not None or args.bag is not None:
        what = "--log" if args.log is not None else "--bag"
        if args.relations is None:
            raise ValueError(f"{what} needs --relations (the ground truth to score it on)")
        paths = (Path(args.log if args.log is not None else args.bag), Path(args.relations))
        rows = PAPER_ROWS if args.log is not None else ()
        if args.bag is not None and not paths[0].exists():
            raise ValueError(f"--bag {paths[0]}: no such bag")
    else:
        data = dataset(args.dataset or "intel")
        rows = PAPER_ROWS_BY_DATASET.get(data.name, ())
        if args.relations is None and data.relations is None:
            raise ValueError(f"dataset {data.name} has no published relations: pass --relations")
        log = locate(data, data.log)
        paths = (log, Path(args.relations) if args.relations is not None
                 else locate(data, data.relations))
    for what, path in zip(("--log", "--relations"), paths, strict=True):
        if not path.is_file() and not (what == "--log" and args.bag is not None):
            raise ValueError(f"{what} {path}: no such file")
    return paths[0], paths[1], rows


def _bag_sha256(path: Path) -> str:
    """sha256 over a bag file, or over the files of a bag folder (sorted by name)."""
    if path.is_file():
        return sha256_file(path)
    import hashlib

    h = hashlib.sha256()
    for f in sorted(p for p in path.iterdir() if p.is_file()):
        h.update(f.name.encode() + b"\0" + sha256_file(f).encode())
    return h.hexdigest()


def run(args: argparse.Namespace) -> int:
    opts = common_options(args)
    if opts.check:
        return run_check(opts)
    bag = bag_options(args)
    log_path, relations_path, paper_rows = data_paths(args)
    _check_inputs(log_path, relations_path, bag)
    specs = args.localizers or [*with_profiles(localizers.available()), *ICP_VARIANTS]
    usable = []
    for spec in specs:
        name, params = resolve(spec)
        try:
            localizers.make(name, **params)  # fail fast on unknown names and bad parameters
        except ImportError as exc:  # a built-in whose module is not installed
            if args.localizers:
                raise ValueError(f"localizer {spec!r} cannot be loaded: {exc}") from exc
            print(f"skipping {spec}: {exc}")
            continue
        usable.append(spec)
    specs = usable
    scans = args.scans if args.scans is not None else (QUICK_SCANS if opts.quick else None)
    if scans is not None and scans < 2:
        raise ValueError(f"--scans must be >= 2, got {scans}")
    base = {"log": str(log_path.resolve()), "bag": bag,
            "log_sha256": sha256_file(log_path) if bag is None else _bag_sha256(log_path),
            "relations": str(relations_path.resolve()),
            "relations_sha256": sha256_file(relations_path), "scans": scans, "seed": 0}
    configs = [{**base, "localizer": spec} for spec in ["raw odometry", *specs]]
    records = run_sweep(replay_task, configs, opts, desc="real")
    first = records[0]["result"]
    title = (f"{log_path.name}: {first['scans']} scans, {first['relations']} relations "
             f"(translation mean +/- std; relations <= {SHORT_GAP_S:.0f} s apart: local accuracy)")
    rows = [_row(r["config"]["localizer"], r) for r in records]
    rows += [{"localizer": label, "trans": _fmt_pm(mean, std) if std else f"{mean:.3f}"}
             for label, mean, std in paper_rows]
    print(format_table(rows, COLUMNS, title))
    summary = {"log": base["log"], "relations": base["relations"], "scans": first["scans"],
               "relation_count": first["relations"],
               "paper_rows": [{"method": m, "trans_mean_m": a, "trans_std_m": s}
                              for m, a, s in paper_rows],
               "localizers": {r["config"]["localizer"]: _summary(r) for r in records}}
    write_json_atomic(opts.out / "real_summary.json", summary)
    try:
        _plot(opts.out / "real_trajectories.png", records)
    except ImportError:
        print("matplotlib not installed: no trajectory plot")
    print(f"results in {opts.out}")
    return 0
