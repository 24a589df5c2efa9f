"""The differential-drive robot's body: its configuration and its box as shapely geometry.

The robot is a box ``length`` x ``width`` driven by two side wheels; the simulation core
(`corridor_env.core`) keeps every robot's state, and `corridor_env.physics` moves the
boxes. Each control step the commanded wheel surface speeds are clipped to the motor limit
``max_wheel_speed`` and reached no faster than ``max_wheel_accel`` allows; the wheels'
true ground speeds (after the unequal-diameter and slip errors of `corridor_env.odometry`)
give the body's forward and angular velocity through the robot's true track width.
"""

from __future__ import annotations

import math

import shapely

from corridor_env.config import RobotConfig
from corridor_env.geometry import Pose2D

__all__ = ["RobotConfig", "footprint", "fits"]

_UNIT_BOX = ((-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0))


def footprint(config: RobotConfig, pose: Pose2D) -> shapely.Polygon:
    """The robot's box at ``pose`` as a shapely polygon [m] (corners as
    `Pose2D.transform_points` maps them, in plain floats: resets call this per robot)."""
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    hl, hw = config.length / 2, config.width / 2
    return shapely.polygons([(pose.x + c * (ux * hl) - s * (uy * hw),
                              pose.y + s * (ux * hl) + c * (uy * hw)) for ux, uy in _UNIT_BOX])


def fits(config: RobotConfig, free_space, pose: Pose2D) -> bool:
    """True when the robot's box at ``pose`` lies wholly in ``free_space``."""
    return bool(free_space.contains(footprint(config, pose)))
