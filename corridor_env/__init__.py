"""corridor-env: a pymunk corridor world with a simulated SICK LMS 200 on a
differential-drive robot, as a Gymnasium environment.

Importing the package registers ``corridor_env/Corridor-v0`` (idempotent); the env
module itself is imported only when the env is made.
"""

from __future__ import annotations

import gymnasium

from corridor_env.geometry import Pose2D, Scan

__all__ = ["Pose2D", "Scan", "ENV_ID", "__version__"]
__version__ = "0.1.0"

ENV_ID = "corridor_env/Corridor-v0"


def _register() -> None:
    if ENV_ID in gymnasium.registry:
        return
    gymnasium.register(
        id=ENV_ID,
        entry_point="corridor_env.env:CorridorEnv",
        vector_entry_point="corridor_env.vector_env:CorridorVectorEnv",
        max_episode_steps=1000,
    )


_register()
