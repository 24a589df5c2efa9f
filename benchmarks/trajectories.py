"""Recorded simulator trajectories: what a replay feeds every localizer.

`record_trajectory` drives the env once per (scenario, seed) through the closed loop
with the ``ground_truth`` oracle (the wavefront planner on the scenario's walls and the
path-tracking controller), so the drive itself does not depend on any localizer. Every
step's scan, wheel-odometry pose and true pose are kept in a `Trajectory`, saved as an
``.npz`` under the results folder. Every localizer replayed on it sees the same scans.

A trajectory's `content_hash` covers its arrays and scan geometry; replay configs name
the file and this hash, so a replay record is tied to the exact scans it saw, and
``--check`` can confirm a recording by driving it again.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from benchmarks.metrics import distance_travelled
from benchmarks.records import sha256_file
from corridor_env import scenarios
from corridor_env.geometry import Pose2D, Scan
from corridor_env.platform import ReplayPlatform

__all__ = [
    "Trajectory",
    "record_trajectory",
    "recording_task",
    "require_same_scenario",
    "scenario_hash",
    "trajectory_file",
]

RECORDING_PLANNER = "wavefront"


def scenario_hash(scenario: str) -> str:
    """SHA-256 of a scenario's TOML file (built-in name or path)."""
    path = Path(scenario)
    if path.suffix != ".toml":
        scenarios.load(scenario)  # names an unknown scenario clearly
        path = scenarios.SCENARIO_DIR / f"{scenario}.toml"
    return sha256_file(path)


def require_same_scenario(config: dict[str, Any]) -> None:
    """``ValueError`` unless ``config["scenario"]`` still hashes to ``config["scenario_hash"]``."""
    if scenario_hash(config["scenario"]) != config["scenario_hash"]:
        raise ValueError(f"scenario {config['scenario']!r} changed since this run was configured "
                         f"(scenario_hash differs): rerun into a fresh --out")


def trajectory_file(scenario: str, seed: int) -> str:
    """Where the recording of ``scenario`` with ``seed`` lives, relative to the results folder."""
    return f"trajectories/{Path(scenario).stem}-seed{seed}.npz"


@dataclass(frozen=True, eq=False)
class Trajectory:
    """One recorded drive. ``ranges`` (N, n_beams) [m] with REP-117 values; the scan
    geometry (``angle_min``, ``angle_increment`` [rad], ``range_min``, ``range_max`` [m]);
    ``stamps`` (N,) [s]; ``odom`` and ``truth`` (N, 3) robot poses [m, m, rad] at each
    scan (odometry frame and world frame); ``mount`` (3,) the laser's pose on the robot;
    ``walls`` (M, 4) map segments [m] for plots."""

    ranges: NDArray[np.float64]
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float
    stamps: NDArray[np.float64]
    odom: NDArray[np.float64]
    truth: NDArray[np.float64]
    mount: NDArray[np.float64]
    walls: NDArray[np.float64]

    def __post_init__(self) -> None:
        n = len(self.stamps)
        if n < 2:
            raise ValueError(f"a trajectory needs at least 2 scans, got {n}")
        shapes = {"ranges": (n, np.shape(self.ranges)[-1]), "odom": (n, 3), "truth": (n, 3),
                  "mount": (3,)}
        for name, shape in shapes.items():
            if np.shape(getattr(self, name)) != shape:
                raise ValueError(f"Trajectory.{name} has shape {np.shape(getattr(self, name))}, "
                                 f"expected {shape}")

    def __len__(self) -> int:
        return len(self.stamps)

    def scan(self, k: int) -> Scan:
        """The ``k``-th scan."""
        return Scan(ranges=self.ranges[k], angle_min=self.angle_min,
                    angle_increment=self.angle_increment, range_min=self.range_min,
                    range_max=self.range_max, stamp=float(self.stamps[k]))

    def odom_increment(self, k: int) -> Pose2D:
        """Odometry motion from scan ``k - 1`` to scan ``k``, in the robot frame at ``k - 1``."""
        return Pose2D.from_array(self.odom[k]).relative_to(Pose2D.from_array(self.odom[k - 1]))

    @property
    def laser_mount(self) -> Pose2D:
        """The laser's pose in the robot frame."""
        return Pose2D.from_array(self.mount)

    def platform(self) -> ReplayPlatform:
        """The recording as an open-loop platform with its ground truth, for the loop."""
        return ReplayPlatform([self.scan(k) for k in range(len(self))], self.odom, self.stamps,
                              mount=self.laser_mount, truth=self.truth,
                              walls=self.walls.reshape(-1, 2, 2))

    def arrays(self) -> dict[str, np.ndarray]:
        """Every field as a numpy array, in field order."""
        return {f.name: np.asarray(getattr(self, f.name), dtype=np.float64) for f in fields(self)}

    def content_hash(self) -> str:
        """SHA-256 of every field's name, shape and float64 bytes."""
        digest = hashlib.sha256()
        for name, value in self.arrays().items():
            digest.update(f"{name}{value.shape}".encode())
            digest.update(np.ascontiguousarray(value).tobytes())
        return digest.hexdigest()

    def save(self, path: str | Path) -> Path:
        """Write an ``.npz`` atomically (temporary file, then ``os.replace``)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        try:
            with os.fdopen(fd, "wb") as fh:
                np.savez_compressed(fh, **self.arrays())
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return path

    @classmethod
    def load(cls, path: str | Path, expected_hash: str | None = None) -> Trajectory:
        """Read an ``.npz``; ``ValueError`` names the file when it is malformed or its content
        hash is not ``expected_hash``."""
        path = Path(path)
        try:
            with np.load(path) as data:
                values: dict[str, Any] = {f.name: data[f.name] for f in fields(cls)}
        except (OSError, KeyError, ValueError) as exc:
            raise ValueError(f"{path}: not a recorded trajectory ({exc})") from None
        for name in ("angle_min", "angle_increment", "range_min", "range_max"):
            if np.shape(values[name]) != ():
                raise ValueError(f"{path}: {name} must be a scalar")
            values[name] = float(values[name])
        traj = cls(**values)
        if expected_hash is not None and traj.content_hash() != expected_hash:
            raise ValueError(f"{path}: content hash differs from the one its replays name "
                             f"(re-recorded or edited); expected {expected_hash}")
        return traj


def record_trajectory(scenario: str, seed: int, max_steps: int) -> tuple[Trajectory, str]:
    """Drive ``scenario`` from the env's reset with ``seed`` to its goal (or ``max_steps``).

    The drive is the closed loop (`corridor_env.loop`) on the simulation with the
    ``ground_truth`` oracle as its localizer and `RECORDING_PLANNER` on the scenario's
    map. Returns the trajectory and how the drive ended: ``"reached"``, ``"stuck"`` (the
    planner found no way on), ``"collision"`` or ``"max steps"``.
    """
    from corridor_env.loop import run_episode  # lazy: it imports the planners

    res = run_episode(scenario=scenario, seed=int(seed), localizer="ground_truth",
                      planner=RECORDING_PLANNER, use_map=True, max_steps=int(max_steps))
    tr = res.trace
    amin, inc, rmin, rmax = tr.scan_geometry
    traj = Trajectory(ranges=tr.ranges, angle_min=amin, angle_increment=inc, range_min=rmin,
                      range_max=rmax, stamps=tr.time, odom=tr.odometry, truth=tr.true_pose,
                      mount=np.asarray(res.laser_mount, dtype=np.float64),
                      walls=res.walls.reshape(-1, 4))
    return traj, "max steps" if res.outcome == "time limit" else res.outcome


def recording_task(config: dict[str, Any], root: str) -> dict[str, Any]:
    """Drive the recording of ``config`` (scenario, seed, max_steps) and summarize it.

    Config: ``scenario``, ``scenario_hash``, ``seed``, ``max_steps``. The result holds the
    content hash (so ``--check`` confirms the drive is reproduced bit for bit), the step
    count, the distance travelled [m] and how the drive ended; the sweep saves the
    trajectory itself as `trajectory_file`.
    """
    require_same_scenario(config)
    traj, outcome = record_trajectory(config["scenario"], config["seed"], config["max_steps"])
    return recording_result(config, traj, outcome)


def recording_result(config: dict[str, Any], traj: Trajectory, outcome: str) -> dict[str, Any]:
    """A recording task's record: the trajectory's content hash (so ``--check`` confirms
    the drive is reproduced bit for bit), how it ended, its steps and distance [m], and
    the trajectory itself as `trajectory_file`."""
    return {
        "sha256": traj.content_hash(),
        "outcome": outcome,
        "steps": len(traj),
        "distance_m": float(distance_travelled(traj.truth)[-1]),
        "files": {trajectory_file(config["scenario"], config["seed"]): traj},
    }
