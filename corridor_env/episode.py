"""An episode's record: the per-step `Trace`, the scored `EpisodeResult` and its files.

`EpisodeResult.from_trace` scores a trace (success, time to goal, path length,
collisions, clearance, localization error, median time per stage). Scores that need the
ground truth are None when the platform had none (a log, the real robot). The result saves as
JSON, as a CARMEN log (odometry and laser, the estimate as the laser pose) and as TUM
trajectory files (``timestamp x y z qx qy qz qw``, readable by evo); every writer
refuses to overwrite an existing file unless given ``overwrite=True``.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Sequence
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from corridor_env.geometry import Pose2D, Scan

if TYPE_CHECKING:
    from corridor_env.loop import LoopConfig

__all__ = ["STAGES", "Trace", "EpisodeResult", "new_path", "saved_paths"]

STAGES = ("localize", "plan", "control", "step")
"""The closed loop's stages, in the column order of `Trace.stage_time`."""

_DTYPES = {"time": np.float64, "localizer_ok": bool, "localizer_reason": str, "command": np.float64, "stuck": bool,
           "wheels": np.float64, "collision": bool, "stage_time": np.float64,
           "platform_time": np.float64}
"""`Trace.from_rows` dtypes of the columns that need one (the others: as numpy infers)."""


@dataclass(frozen=True, eq=False)
class Trace:
    """Per-step record of an episode; row ``k`` is the state after ``k`` env steps.

    ``time`` (N,) [s] sim time; ``true_pose``, ``estimate``, ``odometry`` (N, 3)
    [m, m, rad]; ``localizer_ok`` (N,) and ``localizer_reason`` (N,) (why an update
    was not ok, else empty); ``ranges`` (N, beams) [m] (REP-117);
    ``command`` (N, 2) [m/s] the planner's world velocity, ``stuck`` (N,) its stuck flag
    and ``wheels`` (N, 2) [m/s] the commanded left/right speeds of the step that led to
    row k (zeros in row 0); ``collision`` (N,); ``clearance`` (N,) [m] from the robot's
    footprint to the nearest wall or mover; ``stage_time`` (N, 4) [s] wall time of
    localize, plan, control and the platform step of that step (zeros in row 0);
    ``platform_time`` (N, len(platform_stages)) [s] the platform's own stages within its
    step (e.g. ``serial``, ``can``). Without ground truth ``true_pose`` and ``clearance``
    are NaN and ``collision`` False.
    """

    time: NDArray[np.float64]
    true_pose: NDArray[np.float64]
    estimate: NDArray[np.float64]
    odometry: NDArray[np.float64]
    localizer_ok: NDArray[np.bool_]
    localizer_reason: NDArray[np.str_]
    ranges: NDArray[np.float64]
    command: NDArray[np.float64]
    stuck: NDArray[np.bool_]
    wheels: NDArray[np.float64]
    collision: NDArray[np.bool_]
    clearance: NDArray[np.float64]
    stage_time: NDArray[np.float64]
    platform_time: NDArray[np.float64]
    scan_geometry: tuple[float, float, float, float]  # angle_min, increment, range_min, range_max
    platform_stages: tuple[str, ...] = ()

    @classmethod
    def from_rows(cls, rows: Sequence[tuple], scan: Scan,
                  platform_stages: Sequence[str] = ()) -> Trace:
        """A trace from per-step rows holding the array fields in declaration order
        (time ... platform_time); ``scan`` gives the scan geometry."""
        columns = zip(*rows, strict=True)
        arrays = {name: np.array(col, dtype=_DTYPES.get(name))
                  for name, col in zip(_array_fields(), columns, strict=True)}
        arrays["platform_time"] = arrays["platform_time"].reshape(len(rows), len(platform_stages))
        return cls(**arrays, scan_geometry=(scan.angle_min, scan.angle_increment,
                                            scan.range_min, scan.range_max),
                   platform_stages=tuple(platform_stages))

    def scan(self, k: int) -> Scan:
        """The scan of row ``k``."""
        amin, inc, rmin, rmax = self.scan_geometry
        return Scan(ranges=self.ranges[k], angle_min=amin, angle_increment=inc, range_min=rmin,
                    range_max=rmax, stamp=float(self.time[k]))

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready lists; non-finite values (REP-117 range codes, absent truth) become
        ``null``."""
        out: dict[str, Any] = {}
        for name in _array_fields():
            a = np.asarray(getattr(self, name))
            out[name] = (np.where(np.isfinite(a), a, None) if a.dtype.kind == "f" else a).tolist()
        out["scan_geometry"] = list(self.scan_geometry)
        out["platform_stages"] = list(self.platform_stages)
        return out


def _array_fields() -> tuple[str, ...]:
    """The names of `Trace`'s per-step arrays, in declaration order."""
    return tuple(f.name for f in fields(Trace) if f.name not in ("scan_geometry",
                                                                  "platform_stages"))


@dataclass(frozen=True, eq=False)
class EpisodeResult:
    """Outcome of one closed-loop episode.

    ``success``: the true final position is within ``success_radius`` of the goal and
    nothing was hit (without ground truth: the planner reported the goal reached; open
    loop, without a goal: the whole log was replayed).
    ``outcome``: ``"reached"``, ``"stuck"``, ``"collision"``, ``"time limit"``,
    ``"end of log"`` or ``"fault"`` (``fault`` then says which part failed and why).
    ``time_to_goal_s`` [s] (None unless reached), ``path_length_m``
    [m] travelled (true), ``collisions``: steps in contact, ``min_clearance_m`` [m],
    ``final_distance_m`` [m] true distance to the goal at the end,
    ``loc_error_rmse_m`` / ``loc_error_max_m`` / ``loc_error_final_m`` [m] position
    error of the estimate, ``heading_error_rmse_rad``: these need ground truth and are
    None where the platform had none (``has_truth`` False; ``final_distance_m`` also
    without a goal). ``stage_time_s`` median wall time per stage [s] (the loop's
    `STAGES`, then the platform's own), ``planner_step_p99_s``. ``start`` / ``goal`` in
    the world frame; ``laser_mount`` the scanner's pose on the robot (the frame of the
    trace's ranges); ``refined`` (N, 3) the final trajectory of a localizer that revises
    its past (``refined_trajectory()``), else None; ``walls`` (M, 2, 2) [m] the platform's
    map segments, or None.
    """

    config: LoopConfig
    success: bool
    outcome: str
    stuck: bool
    stuck_reason: str
    fault: str
    has_truth: bool
    steps: int
    sim_time_s: float
    time_to_goal_s: float | None
    path_length_m: float | None
    collisions: int | None
    min_clearance_m: float | None
    final_distance_m: float | None
    loc_error_rmse_m: float | None
    loc_error_max_m: float | None
    loc_error_final_m: float | None
    heading_error_rmse_rad: float | None
    localizer_ok_share: float
    stage_time_s: dict[str, float]
    planner_step_p99_s: float
    start: tuple[float, float, float]
    goal: tuple[float, float] | None
    laser_mount: tuple[float, float, float]
    trace: Trace
    refined: NDArray[np.float64] | None = None
    walls: NDArray[np.float64] | None = None

    @classmethod
    def from_trace(cls, config: LoopConfig, tr: Trace, *, outcome: str, stuck_reason: str,
                   reached_at: float | None, start: Pose2D, goal: tuple[float, float] | None,
                   success_radius: float, laser_mount: tuple[float, float, float],
                   fault: str = "", has_truth: bool = True,
                   refined: NDArray[np.float64] | None = None,
                   walls: NDArray[np.float64] | None = None) -> EpisodeResult:
        """Score a finished episode's trace. ``reached_at`` [s]: the platform time the goal
        was reached (None if it was not); ``success_radius`` [m]: see the class docstring."""
        n = len(tr.time)
        stages = tr.stage_time[1:] if n > 1 else np.zeros((1, len(STAGES)))
        extra = tr.platform_time[1:] if n > 1 else np.zeros((1, len(tr.platform_stages)))
        stage_time = {s: float(np.median(stages[:, k])) for k, s in enumerate(STAGES)}
        stage_time |= {s: float(np.median(extra[:, k])) for k, s in enumerate(tr.platform_stages)}
        scores = _truth_scores(tr, goal, success_radius) if has_truth else {
            "success": outcome == ("reached" if goal is not None else "end of log"),
            "path_length_m": None, "collisions": None,
            "min_clearance_m": None, "final_distance_m": None, "loc_error_rmse_m": None,
            "loc_error_max_m": None, "loc_error_final_m": None, "heading_error_rmse_rad": None}
        return cls(
            config=config,
            outcome=outcome,
            stuck=outcome == "stuck",
            stuck_reason=stuck_reason,
            fault=fault,
            has_truth=has_truth,
            steps=n - 1,
            sim_time_s=float(tr.time[-1] - tr.time[0]),
            time_to_goal_s=None if reached_at is None else float(reached_at - tr.time[0]),
            **scores,
            localizer_ok_share=float(tr.localizer_ok.mean()),
            stage_time_s=stage_time,
            planner_step_p99_s=float(np.percentile(stages[:, 1], 99)),
            start=(start.x, start.y, start.theta),
            goal=goal,
            laser_mount=laser_mount,
            trace=tr,
            refined=refined,
            walls=walls,
        )

    def summary(self) -> dict[str, Any]:
        """Every figure except the trace, the refined trajectory and the map, JSON-ready."""
        out = {k: v for k, v in self.__dict__.items() if k not in ("trace", "config", "refined",
                                                                   "walls")}
        out["config"] = json.loads(json.dumps(asdict(self.config), default=str))
        return out

    def save_json(self, path: str | os.PathLike[str], with_trace: bool = True,
                  overwrite: bool = False) -> Path:
        """Write the summary (and the trace) as JSON; an existing file is refused unless
        ``overwrite``."""
        data = self.summary()
        if with_trace:
            data["trace"] = self.trace.as_dict()
        return _write_new(path, json.dumps(data, indent=1, allow_nan=False) + "\n", overwrite)

    def save_tum(self, path: str | os.PathLike[str], which: str = "estimate",
                 overwrite: bool = False) -> Path:
        """A TUM trajectory file (``timestamp x y z qx qy qz qw`` per line) of the
        ``"estimate"``, ``"true"`` pose or ``"odometry"``; readable by ``evo_ape tum``."""
        poses = {"estimate": self.trace.estimate, "true": self.trace.true_pose,
                 "odometry": self.trace.odometry}.get(which)
        if poses is None:
            raise ValueError(f"save_tum which must be 'estimate', 'true' or 'odometry', got {which!r}")
        if which == "true" and not self.has_truth:
            raise ValueError("save_tum 'true': this platform gave no ground truth")
        lines = [
            f"{t:.6f} {x:.6f} {y:.6f} 0.000000 0.000000 0.000000 {math.sin(th / 2):.9f} "
            f"{math.cos(th / 2):.9f}"
            for t, (x, y, th) in zip(self.trace.time, poses, strict=True)
        ]
        return _write_new(path, "\n".join(lines) + "\n", overwrite)

    def save_carmen(self, path: str | os.PathLike[str], overwrite: bool = False) -> Path:
        """A CARMEN log: an ODOM and a FLASER line per step (the odometry pose as the
        odometry fields, the localizer's estimate as the laser pose)."""
        from hardware.logs import CarmenWriter  # lazy: corridor_env never imports hardware

        tr = self.trace
        with CarmenWriter(path, host="corridor_env", start_stamp=float(tr.time[0]),
                          overwrite=overwrite) as writer:
            writer.write_comment(
                f"corridor_env.loop scenario={self.config.scenario} localizer="
                f"{self.config.localizer} planner={self.config.planner} seed={self.config.seed}"
            )
            for k in range(len(tr.time)):
                odom = Pose2D.from_array(tr.odometry[k])
                writer.write_odom(odom, float(tr.time[k]))
                writer.write_laser(tr.scan(k), odom, laser_pose=Pose2D.from_array(tr.estimate[k]))
        return Path(path)

    def save_bag(self, path: str | os.PathLike[str], storage: str | None = None,
                 overwrite: bool = False) -> Path:
        """A ROS bag (``*.bag`` ROS 1, else a ROS 2 bag folder, mcap for ``*.mcap``):
        /scan, /odom, TF, /estimate and /ground_truth (`hardware.bags.write_episode_bag`)."""
        from hardware.bags import write_episode_bag  # lazy: corridor_env never imports hardware

        return write_episode_bag(self, path, storage=storage, overwrite=overwrite)

    def save_all(self, folder: str | os.PathLike[str], stem: str = "episode",
                 overwrite: bool = False, bag: str | None = None) -> list[Path]:
        """JSON, CARMEN log and TUM files (estimate, and truth where there is one) into
        ``folder``, and with ``bag`` (``"mcap"``, ``"sqlite3"`` or ``"ros1"``) a ROS bag
        (``<stem>_bag`` folder or ``<stem>.bag``); if any of them exists, nothing is
        written unless ``overwrite``."""
        out = Path(folder)
        paths = saved_paths(out, stem)
        if not self.has_truth:
            paths = paths[:3]
        if bag not in (None, "mcap", "sqlite3", "ros1"):
            raise ValueError(f"bag must be None, 'mcap', 'sqlite3' or 'ros1', got {bag!r}")
        bag_path = None if bag is None else out / (f"{stem}.bag" if bag == "ros1" else f"{stem}_bag")
        if bag_path is not None and bag_path.exists() and not overwrite:
            raise ValueError(f"{bag_path} exists; refusing to overwrite it (allow it with "
                             "overwrite / --overwrite)")
        for p in paths:
            new_path(p, overwrite)  # check them all before writing any
        out.mkdir(parents=True, exist_ok=True)
        saved = [
            self.save_json(paths[0], overwrite=overwrite),
            self.save_carmen(paths[1], overwrite=overwrite),
            self.save_tum(paths[2], "estimate", overwrite=overwrite),
        ]
        if self.has_truth:
            saved.append(self.save_tum(paths[3], "true", overwrite=overwrite))
        if bag_path is not None:
            saved.append(self.save_bag(bag_path, storage=None if bag == "ros1" else bag,
                                       overwrite=overwrite))
        return saved


def _truth_scores(tr: Trace, goal: tuple[float, float] | None, success_radius: float
                  ) -> dict[str, Any]:
    """The scores that compare the trace with the ground truth."""
    xy = tr.true_pose[:, :2]
    error = np.hypot(*(tr.estimate[:, :2] - xy).T)
    heading = np.abs(np.angle(np.exp(1j * (tr.estimate[:, 2] - tr.true_pose[:, 2]))))
    final_distance = (None if goal is None
                      else float(math.hypot(goal[0] - xy[-1, 0], goal[1] - xy[-1, 1])))
    collisions = int(tr.collision.sum())
    return {
        "success": bool(final_distance is not None and final_distance <= success_radius
                        and collisions == 0),
        "path_length_m": float(np.hypot(*np.diff(xy, axis=0).T).sum()),
        "collisions": collisions,
        "min_clearance_m": float(tr.clearance.min()),
        "final_distance_m": final_distance,
        "loc_error_rmse_m": float(np.sqrt(np.mean(error**2))),
        "loc_error_max_m": float(error.max()),
        "loc_error_final_m": float(error[-1]),
        "heading_error_rmse_rad": float(np.sqrt(np.mean(heading**2))),
    }


def saved_paths(folder: str | os.PathLike[str], stem: str = "episode") -> list[Path]:
    """The files `EpisodeResult.save_all` writes: JSON, CARMEN log, TUM estimate and truth."""
    out = Path(folder)
    return [out / f"{stem}.json", out / f"{stem}.clf", out / f"{stem}_estimate.tum",
            out / f"{stem}_true.tum"]


def new_path(path: str | os.PathLike[str], overwrite: bool = False) -> Path:
    """``path`` as a Path; ValueError if a file is already there, unless ``overwrite``."""
    p = Path(path)
    if p.exists() and not overwrite:
        raise ValueError(f"{p} exists; refusing to overwrite it (allow it with overwrite / "
                         f"--overwrite)")
    if p.is_dir():
        raise ValueError(f"{p} is a folder, not a file")
    return p


def _write_new(path: str | os.PathLike[str], text: str, overwrite: bool = False) -> Path:
    """Write ``text`` to the file ``path`` (via a ``.part`` file, then renamed); an existing
    file is refused unless ``overwrite``."""
    p = new_path(path, overwrite)
    tmp = p.with_name(p.name + ".part")
    tmp.write_text(text)
    os.replace(tmp, p)
    return p
