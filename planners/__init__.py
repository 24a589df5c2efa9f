"""Pluggable planners and the path-tracking controller.

``planners.make(name, **params)`` builds a planner; ``planners.available()`` lists the
names, including third-party classes from the entry-point group ``corridor_env.planners``.
Built-ins: ``potential_field`` (the thesis's section 6), ``wavefront`` (a navigation
function on an occupancy grid, free of local minima) and ``dwa`` (the dynamic window
approach on the wavefront's global path, tracking people from the scans). `Controller` turns a planner's
`Command` into left/right wheel speeds.
"""

from __future__ import annotations

from typing import Any

from corridor_env.registry import Registry
from planners.base import Command, Planner, PlannerParams
from planners.controller import Controller, ControllerParams

__all__ = [
    "Command",
    "Controller",
    "ControllerParams",
    "Planner",
    "PlannerParams",
    "available",
    "make",
    "register",
    "registry",
]

registry: Registry[Planner] = Registry(
    "planner",
    "corridor_env.planners",
    {
        "potential_field": "planners.potential_field:PotentialFieldPlanner",
        "wavefront": "planners.wavefront:WavefrontPlanner",
        "dwa": "planners.dwa:DwaPlanner",
    },
)


def make(name: str, **params: Any) -> Planner:
    """Build the planner registered as ``name`` with its parameters."""
    return registry.make(name, **params)


def available() -> list[str]:
    """Names of every planner that `make` accepts."""
    return registry.available()


register = registry.register
