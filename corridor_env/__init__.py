"""corridor-env: a pymunk corridor world with a simulated SICK LMS 200 on a
differential-drive robot, as a Gymnasium environment.

Importing the package registers ``corridor_env/Corridor-v0`` (idempotent) without
importing gymnasium itself: at once when gymnasium is already loaded, otherwise as soon
as it is imported (a one-shot import hook). So ``import corridor_env`` (and the plain
types in `corridor_env.types`, which ``localizers``, ``planners`` and ``hardware`` use)
loads neither gymnasium nor pymunk; the env modules load only when the env is made.
"""

from __future__ import annotations

import importlib.abc
import sys
from types import ModuleType

from corridor_env.geometry import Pose2D, Scan

__all__ = ["Pose2D", "Scan", "ENV_ID", "__version__"]
__version__ = "0.1.0"

ENV_ID = "corridor_env/Corridor-v0"


def _register(gymnasium: ModuleType) -> None:
    if ENV_ID in gymnasium.registry:
        return
    gymnasium.register(
        id=ENV_ID,
        entry_point="corridor_env.env:CorridorEnv",
        vector_entry_point="corridor_env.vector_env:CorridorVectorEnv",
        max_episode_steps=1000,
    )


class _RegisterOnImport(importlib.abc.MetaPathFinder):
    """Finds nothing itself: wraps gymnasium's loader so that the env is registered
    right after ``gymnasium`` has been executed, then removes itself."""

    def find_spec(self, name, path=None, target=None):  # noqa: D102 - MetaPathFinder API
        if name != "gymnasium":
            return None
        sys.meta_path.remove(self)
        spec = None
        for finder in sys.meta_path:  # the finders that would have found it without us
            find = getattr(finder, "find_spec", None)
            spec = find(name, path, target) if find is not None else None
            if spec is not None:
                break
        if spec is None or spec.loader is None or not hasattr(spec.loader, "exec_module"):
            return spec
        loader = spec.loader
        exec_module = loader.exec_module

        def exec_and_register(module: ModuleType) -> None:
            exec_module(module)
            _register(module)

        loader.exec_module = exec_and_register  # type: ignore[method-assign]
        return spec


def __getattr__(name: str) -> ModuleType:
    """Submodules on first use, so ``corridor_env.scenarios.available()`` works after a
    bare ``import corridor_env`` (the submodule is imported only then)."""
    import importlib
    import importlib.util

    if not name.startswith("_") and importlib.util.find_spec(f"{__name__}.{name}") is not None:
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


if "gymnasium" in sys.modules:
    _register(sys.modules["gymnasium"])
elif not any(isinstance(f, _RegisterOnImport) for f in sys.meta_path):
    sys.meta_path.insert(0, _RegisterOnImport())
