"""Build a ROS ``map_server`` map from a recorded log or bag: ``python -m localizers.map``.

    python -m localizers.map --log intel.clf --out maps/intel [--localizer icp_graph]
        [--resolution 0.05] [--format pgm|png] [--overwrite]
    python -m localizers.map --bag run.bag --out maps/run [--scan-topic /scan]
        [--odom-topic /odom | --odom-frame odom --base-frame base_link] ...

A ROS 1 or ROS 2 bag is read as `benchmarks real --bag` reads it (`hardware.bags`: the
same flags and `hardware.bags.read_log`): scans from ``--scan-topic``, odometry from
``--odom-topic`` or, without it, the TF ``--odom-frame`` -> ``--base-frame``, and the
laser's mount from the TF to the scans' frame. The log is replayed through the localizer (open loop, as `benchmarks real` does); a SLAM
method's final trajectory (``revises_past``), else its online estimates, places the scans
into a log-odds occupancy grid (`localizers.mapping`), written as ``DIR/map.yaml`` +
``DIR/map.pgm`` (`corridor_env.mapfile.write_map`) with a picture of the map and the
trajectory, ``DIR/map_picture.png`` (when matplotlib is installed).
"""

from __future__ import annotations

import argparse
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from scipy.ndimage import minimum_filter

import localizers
from corridor_env.cli import ArgumentParser, add_version, existing_file, localizer_name, run_cli
from corridor_env.mapfile import OccupancyGrid, write_map
from hardware.bags import add_bag_arguments, bag_options
from localizers.mapping import MappingParams, build_map

__all__ = ["build_parser", "main", "map_from_log", "save_map_picture"]

_PICTURE_PIXELS = 1200
"""About the picture's width in pixels (8 in at 150 dpi)."""


def map_from_log(log_path: Path, localizer: str = "icp_graph",
                 params: MappingParams | None = None, bag: Mapping[str, Any] | None = None,
                 ) -> tuple[OccupancyGrid, np.ndarray]:
    """The occupancy grid of a CARMEN log, or of a bag read with `hardware.bags.read_bag`'s
    options ``bag``, and the trajectory (N, 3) that built it (``params``: the defaults of
    `MappingParams` when None)."""
    from corridor_env.loop import run_on  # lazy: the loop imports the planners
    from corridor_env.platform import ReplayPlatform
    from hardware.bags import read_log
    from hardware.logs import scan_of
    from hardware.platforms import log_mount

    log = read_log(log_path, bag)
    if len(log.laser) < 2:
        raise ValueError(f"{log_path}: {len(log.laser)} laser scans; a map needs 2 or more")
    laser = log.laser
    mount = log_mount(log)
    scans = [scan_of(laser, i) for i in range(len(laser))]
    loc = localizers.make(localizer, laser_mount=mount)
    platform = ReplayPlatform(scans, laser.odom_pose, laser.stamp, mount=mount)
    result = run_on(platform, localizer_object=loc, planner=None)
    poses = result.refined if result.refined is not None else result.trace.estimate
    return build_map(poses, scans, mount, params), np.asarray(poses)


def save_map_picture(grid: OccupancyGrid, path: Path, trajectory: np.ndarray | None = None,
                     title: str = "") -> Path:
    """A PNG of ``grid`` (occupied black, free white, unknown grey) in world metres, with
    ``trajectory`` (N, >= 2) drawn over it."""
    from matplotlib.figure import Figure

    shade = np.full(grid.data.shape, 0.8)
    shade[grid.free()] = 1.0
    shade[grid.occupied()] = 0.0
    thin = max(1, int(np.ceil(max(grid.width, grid.height) / _PICTURE_PIXELS)))
    if thin > 1:  # keep one-cell walls visible once the picture has fewer pixels than cells
        shade = minimum_filter(shade, size=2 * thin - 1)
    o, res = grid.origin, grid.resolution
    extent = (o.x, o.x + grid.width * res, o.y, o.y + grid.height * res)
    fig = Figure(figsize=(8, 8 * grid.height / max(grid.width, 1) + 0.5), layout="constrained")
    ax = fig.add_subplot()
    ax.imshow(shade, cmap="gray", vmin=0.0, vmax=1.0, origin="lower", extent=extent,
              interpolation="nearest")
    if trajectory is not None and len(trajectory):
        ax.plot(trajectory[:, 0], trajectory[:, 1], color="tab:red", linewidth=0.5)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title or f"occupancy grid, {res * 100:.0f} cm cells")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=150)
    return path


def existing_bag(text: str) -> Path:
    """The path of an existing bag: a ROS 1 file or a ROS 2 folder (or a file in one)."""
    path = Path(text)
    if not path.exists():
        raise argparse.ArgumentTypeError(f"{text}: no such bag")
    return path


def build_parser() -> argparse.ArgumentParser:
    """The command line's parser."""
    parser = ArgumentParser(prog="python -m localizers.map",
                            description="Build a ROS map_server map (YAML + image) from a "
                                        "CARMEN log or a ROS bag replayed through a "
                                        "localizer.")
    add_version(parser)
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--log", type=existing_file, default=None, help="CARMEN log (.clf)")
    source.add_argument("--bag", type=existing_bag, default=None,
                        help="a ROS 1 (*.bag) or ROS 2 (folder; sqlite3 or mcap) bag")
    add_bag_arguments(parser)
    parser.add_argument("--out", type=Path, required=True,
                        help="output folder (map.yaml, map.pgm/png, map_picture.png)")
    parser.add_argument("--localizer", type=localizer_name, default="icp_graph",
                        help="localizer whose trajectory places the scans (default: "
                             "%(default)s)")
    parser.add_argument("--resolution", type=float, default=MappingParams().resolution_m,
                        help="cell side [m] (default: %(default)s)")
    parser.add_argument("--format", choices=("pgm", "png"), default="pgm",
                        help="image format (default: %(default)s)")
    parser.add_argument("--overwrite", action="store_true", help="replace existing files")
    return parser


def main(argv: list[str] | None = None) -> int:
    """The command line; see the module docstring."""
    args = build_parser().parse_args(argv)

    def work() -> int:
        bag = bag_options(args)
        source = args.log if bag is None else args.bag
        params = MappingParams(resolution_m=args.resolution)
        yaml_path = args.out / "map.yaml"
        picture = args.out / "map_picture.png"
        if not args.overwrite:
            for p in (yaml_path, yaml_path.with_suffix("." + args.format), picture):
                if p.exists():
                    raise FileExistsError(f"{p} exists (pass --overwrite to replace it)")
        grid, poses = map_from_log(source, args.localizer, params, bag)
        written = write_map(grid, yaml_path, image_format=args.format, overwrite=args.overwrite)
        print(f"map {grid.width} x {grid.height} cells of {grid.resolution} m: {written}")
        try:
            print(f"picture: {save_map_picture(grid, picture, poses, source.name)}")
        except ImportError:
            print("matplotlib not installed: no map picture")
        return 0

    return run_cli("python -m localizers.map", work)


if __name__ == "__main__":
    raise SystemExit(main())
