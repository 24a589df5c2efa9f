"""The plain types in one place: poses, scans, scan geometry, configs, registries and the
LMS 200 constants.

Everything here imports numpy and the standard library only (no gymnasium, pymunk or
numba), so ``localizers``, ``planners`` and ``hardware`` use it without loading the
simulation. Each name is defined in a small module of its own and re-exported here.
"""

from __future__ import annotations

from corridor_env.config import OdometryConfig, RewardConfig, RobotConfig, build
from corridor_env.geometry import Pose2D, Scan, wrap_angle
from corridor_env.laser_source import LASERS, LaserSource, ScanGeometry, require_mount
from corridor_env.lms200_spec import RANGE_MODES, REVOLUTION_S, VARIANTS, LMS200Config
from corridor_env.registry import Registry

__all__ = [
    "Pose2D", "Scan", "wrap_angle", "ScanGeometry", "LaserSource", "LASERS", "require_mount",
    "Registry", "build", "RobotConfig", "RewardConfig", "OdometryConfig", "LMS200Config",
    "REVOLUTION_S", "VARIANTS", "RANGE_MODES",
]
