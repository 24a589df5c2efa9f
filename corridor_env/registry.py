"""A registry of pluggable strategies chosen by name (localizers, planners).

Built-in strategies are named by ``"module:Class"`` strings and imported only when made,
so importing a package never imports every method. Third-party classes plug in through
a ``importlib.metadata`` entry-point group (for example ``corridor_env.localizers``).
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from importlib.metadata import entry_points
from typing import Any, Generic, TypeVar

T = TypeVar("T")

__all__ = ["Registry", "load_object"]


def load_object(target: str) -> Any:
    """Import ``"package.module:Attribute"`` and return the attribute."""
    module_name, sep, attr = target.partition(":")
    if not sep or not attr:
        raise ValueError(f"expected 'module:Attribute', got {target!r}")
    return getattr(importlib.import_module(module_name), attr)


class Registry(Generic[T]):
    """Name -> class lookup with lazy built-ins and entry-point plugins.

    ``kind`` names what is registered (used in error messages); ``group`` is the
    entry-point group searched for third-party classes.
    """

    def __init__(self, kind: str, group: str, builtins: Mapping[str, str]) -> None:
        self.kind = kind
        self.group = group
        self._targets: dict[str, str] = dict(builtins)
        self._classes: dict[str, type[T]] = {}

    def register(self, name: str, cls: type[T] | None = None) -> Any:
        """Register ``cls`` under ``name``; usable as a decorator ``@registry.register(n)``."""
        if not name or not name.isidentifier():
            raise ValueError(f"{self.kind} name must be an identifier, got {name!r}")

        def add(c: type[T]) -> type[T]:
            known = self._classes.get(name)
            builtin = self._targets.get(name)
            if (known is not None and known is not c) or (
                known is None and builtin is not None and builtin != f"{c.__module__}:{c.__qualname__}"
            ):
                raise ValueError(f"a {self.kind} named {name!r} is already registered")
            self._classes[name] = c
            return c

        return add(cls) if cls is not None else add

    def _plugins(self) -> dict[str, Any]:
        return {ep.name: ep for ep in entry_points(group=self.group)}

    def available(self) -> list[str]:
        """Sorted names of built-in, registered and plugged-in classes."""
        return sorted(set(self._targets) | set(self._classes) | set(self._plugins()))

    def get(self, name: str) -> type[T]:
        """The class registered as ``name``; ``ValueError`` naming the choices if unknown."""
        if name in self._classes:
            return self._classes[name]
        if name in self._targets:
            cls = load_object(self._targets[name])
        else:
            plugin = self._plugins().get(name)
            if plugin is None:
                raise ValueError(
                    f"unknown {self.kind} {name!r}; available: {', '.join(self.available())}"
                )
            cls = plugin.load()
        self._classes[name] = cls
        return cls

    def make(self, name: str, **params: Any) -> T:
        """Instantiate the class registered as ``name`` with keyword parameters."""
        return self.get(name)(**params)
