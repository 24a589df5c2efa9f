"""Pluggable localizers: the thesis's three methods and two baselines.

``localizers.make(name, **params)`` builds one; ``localizers.available()`` lists the
names, including third-party classes from the entry-point group
``corridor_env.localizers``.
"""

from __future__ import annotations

from typing import Any

from corridor_env.registry import Registry
from localizers.base import Estimate, Localizer

__all__ = ["Estimate", "Localizer", "make", "available", "register", "registry"]

registry: Registry[Localizer] = Registry(
    "localizer",
    "corridor_env.localizers",
    {
        "split_merge": "localizers.split_merge:SplitMergeLocalizer",
        "ransac_ga": "localizers.ransac_ga:RansacGALocalizer",
        "wall_distance": "localizers.wall_distance:WallDistanceLocalizer",
        "odometry": "localizers.odometry:OdometryLocalizer",
        "icp": "localizers.icp:ICPLocalizer",
        "icp_graph": "localizers.icp_graph:ICPGraphLocalizer",
    },
)


def make(name: str, **params: Any) -> Localizer:
    """Build the localizer registered as ``name`` with its parameters."""
    return registry.make(name, **params)


def available() -> list[str]:
    """Names of every localizer that `make` accepts."""
    return registry.available()


register = registry.register
