"""How the benchmarks name a localizer row: a registry name, a name with parameters, or
one of the two profiles of a thesis method.

``"split_merge thesis (laser only)"`` is ``localizers.make("split_merge",
profile="thesis")`` and ``"split_merge fused"`` the default profile; `with_profiles`
lists each thesis method both ways, beside the other names. ``"name:key=value,..."``
gives parameters (values are Python literals).
"""

from __future__ import annotations

import ast
from collections.abc import Iterable
from typing import Any

__all__ = ["THESIS_METHODS", "FUSED", "LASER_ONLY", "base_name", "parse_spec", "resolve",
           "with_profiles"]

THESIS_METHODS = ("split_merge", "ransac_ga", "wall_distance")
LASER_ONLY = " thesis (laser only)"
FUSED = " fused"


def parse_spec(spec: str) -> tuple[str, dict[str, Any]]:
    """``"name"`` or ``"name:key=value,key=value"`` -> (name, params); values are Python
    literals (numbers, booleans, strings)."""
    name, _, rest = spec.partition(":")
    params: dict[str, Any] = {}
    for item in filter(None, rest.split(",")):
        key, eq, text = item.partition("=")
        if not eq or not key.strip():
            raise ValueError(f"localizer spec {spec!r}: expected key=value, got {item!r}")
        try:
            params[key.strip()] = ast.literal_eval(text.strip())
        except (ValueError, SyntaxError):
            params[key.strip()] = text.strip()
    if not name:
        raise ValueError(f"localizer spec {spec!r} has no name")
    return name, params


def resolve(entry: str) -> tuple[str, dict[str, Any]]:
    """The registry name and parameters of a row name (see the module docstring)."""
    for suffix, profile in ((LASER_ONLY, "thesis"), (FUSED, "fused")):
        if entry.endswith(suffix) and entry[: -len(suffix)] in THESIS_METHODS:
            return entry[: -len(suffix)], {"profile": profile}
    return parse_spec(entry)


def base_name(entry: str) -> str:
    """The registry name of a row name."""
    return resolve(entry)[0]


def with_profiles(names: Iterable[str]) -> tuple[str, ...]:
    """``names`` with each thesis method listed twice: laser only, then fused."""
    out: list[str] = []
    for n in names:
        out += [n + LASER_ONLY, n + FUSED] if n in THESIS_METHODS else [n]
    return tuple(out)
