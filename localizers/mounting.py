"""The laser's mounting pose on the robot, shared by the thesis localizers.

Scans are in the sensor frame; the estimates are robot poses. With the sensor at
``mount`` in the robot frame, a robot motion ``odom`` is the sensor motion
``mount^-1 ⊕ odom ⊕ mount`` and back.
"""

from __future__ import annotations

from typing import Any

from corridor_env.geometry import Pose2D

__all__ = ["as_mount", "robot_motion", "sensor_motion"]


def as_mount(owner: object, name: str = "laser_mount") -> None:
    """Turn ``owner.<name>`` (a Pose2D or an ``(x, y, theta)`` sequence) into a Pose2D in
    place, for a frozen dataclass's ``__post_init__``; ValueError naming the field."""
    value: Any = getattr(owner, name)
    if not isinstance(value, Pose2D):
        try:
            value = Pose2D.from_array(value)
        except (TypeError, ValueError) as err:
            raise ValueError(
                f"{type(owner).__name__}.{name} must be a Pose2D or (x, y, theta), got {value!r}"
            ) from err
        object.__setattr__(owner, name, value)


def sensor_motion(odom: Pose2D, mount: Pose2D) -> Pose2D:
    """The sensor's motion for the robot motion ``odom`` (both in their previous frames)."""
    return mount.inverse().compose(odom).compose(mount)


def robot_motion(delta: Pose2D, mount: Pose2D) -> Pose2D:
    """The robot's motion for the sensor motion ``delta``."""
    return mount.compose(delta).compose(mount.inverse())
