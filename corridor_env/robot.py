"""The differential-drive robot: a dynamic pymunk box driven by its two side wheels.

Each control step the commanded left/right wheel surface speeds are clipped to the
motor limit ``max_wheel_speed`` and reached no faster than ``max_wheel_accel`` allows.
The wheels' true ground speeds (after the unequal-diameter and slip errors of
`corridor_env.odometry`) give the body's forward and angular velocity through the
robot's true track width; pymunk then moves the box and resolves contacts with walls
and people, so a robot pushing into a wall stops while its wheels keep turning.
"""

from __future__ import annotations

import math

import pymunk
import shapely

from corridor_env.config import RobotConfig
from corridor_env.geometry import Pose2D
from corridor_env.world import ROBOT_COLLISION_TYPE, World

__all__ = ["RobotConfig", "Robot", "footprint", "fits"]


_UNIT_BOX = ((-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0))


def footprint(config: RobotConfig, pose: Pose2D) -> shapely.Polygon:
    """The robot's box at ``pose`` as a shapely polygon [m] (corners as
    `Pose2D.transform_points` maps them, in plain floats: the vector env's resets call
    this per robot)."""
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    hl, hw = config.length / 2, config.width / 2
    return shapely.polygons([(pose.x + c * (ux * hl) - s * (uy * hw),
                              pose.y + s * (ux * hl) + c * (uy * hw)) for ux, uy in _UNIT_BOX])


def fits(config: RobotConfig, free_space, pose: Pose2D) -> bool:
    """True when the robot's box at ``pose`` lies wholly in ``free_space``."""
    return bool(free_space.contains(footprint(config, pose)))


class Robot:
    """The robot's body in a `World`, with its current wheel speeds.

    ``wheel_speeds`` [m/s] are the nominal surface speeds the motors run at (what the
    encoders see); ``ground_scale`` (left, right) and ``true_track`` [m] turn them into
    the true motion (set from the drawn odometry errors).
    """

    def __init__(self, config: RobotConfig, world: World, pose: Pose2D) -> None:
        self.config = config
        self.world = world
        moment = pymunk.moment_for_box(config.mass, (config.length, config.width))
        self.body = pymunk.Body(config.mass, moment)
        self.body.position = (pose.x, pose.y)
        self.body.angle = pose.theta
        self.shape = pymunk.Poly.create_box(self.body, (config.length, config.width))
        self.shape.collision_type = ROBOT_COLLISION_TYPE
        self.shape.friction = 0.5
        world.space.add(self.body, self.shape)
        world.robot = self
        self.wheel_speeds = (0.0, 0.0)
        self.ground_scale = (1.0, 1.0)
        self.true_track = config.track_width
        self.collided = False
        # every substep while touching (as the vector env reads the active arbiters)
        world.space.on_collision(ROBOT_COLLISION_TYPE, None, pre_solve=self._on_contact)

    def _on_contact(self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object) -> None:
        self.collided = True

    @property
    def pose(self) -> Pose2D:
        """True pose of the box centre (world frame)."""
        x, y = self.body.position
        return Pose2D(x, y, self.body.angle)

    def command(self, left: float, right: float, dt: float) -> tuple[float, float]:
        """Move the wheel speeds toward the command (clipped to the motor limit) within
        the acceleration limit over ``dt`` [s]; returns the new wheel speeds [m/s]."""
        c = self.config
        dv = c.max_wheel_accel * dt
        vmax = c.max_wheel_speed
        now_left, now_right = self.wheel_speeds
        left = min(max(min(max(left, -vmax), vmax), now_left - dv), now_left + dv)
        right = min(max(min(max(right, -vmax), vmax), now_right - dv), now_right + dv)
        self.wheel_speeds = (left, right)
        return self.wheel_speeds

    def before_substep(self, h: float) -> None:
        """Set the body's velocity from the wheels' true ground speeds for a pymunk step
        of ``h`` [s] (called by `World.step`). The velocity points along the heading at
        mid-step, so pymunk's Euler step follows the arc to second order."""
        (left, right), (scale_left, scale_right) = self.wheel_speeds, self.ground_scale
        vl = left * scale_left
        vr = right * scale_right
        v = 0.5 * (vl + vr)
        w = (vr - vl) / self.true_track
        body = self.body
        a = body.angle + 0.5 * w * h
        body.velocity = (v * math.cos(a), v * math.sin(a))
        body.angular_velocity = w
