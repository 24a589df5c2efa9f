"""One JSON record per benchmark run, written atomically and keyed by its configuration.

A record is a plain dict::

    {"key": ..., "task": "module:function", "version": corridor_env.__version__,
     "config": {...}, "seed": ..., "scenario_hash": ..., "result": {...},
     "timing": {...}, "files": [...], "created": ISO time}

``key`` is a hash of the task name, the package version and the canonical JSON of the
configuration, so the same run always lands in the same file and a rerun of a sweep
skips what already finished. ``result`` holds the deterministic figures (compared bit for
bit by ``--check``); ``timing`` holds wall-clock measurements, which are never compared;
``files`` lists the files (relative to the results folder) the run produced.
Files are written to a temporary file in the same folder and moved into place with
``os.replace``, so a killed sweep leaves either the whole record or none.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from collections.abc import Iterator, Mapping
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

import corridor_env

__all__ = [
    "RecordStore",
    "canonical_json",
    "config_key",
    "jsonable",
    "make_record",
    "sha256_file",
    "write_json_atomic",
]

KEY_LENGTH = 20
"""Hex digits of the SHA-256 kept in a record key (80 bits)."""

RECORD_FIELDS = ("key", "task", "version", "config", "seed", "scenario_hash", "result", "timing")


def jsonable(value: Any) -> Any:
    """``value`` with numpy scalars and arrays, tuples and paths turned into JSON types."""
    if isinstance(value, Mapping):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return float(value)
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    return value


def canonical_json(value: Any) -> str:
    """Compact JSON with sorted keys: equal values give equal text, floats round-trip exactly."""
    return json.dumps(value, sort_keys=True, separators=(",", ":"))


def config_key(task: str, config: Mapping[str, Any], version: str = corridor_env.__version__) -> str:
    """The record key of running ``task`` on ``config`` with package ``version``."""
    text = canonical_json({"task": task, "version": version, "config": jsonable(config)})
    return hashlib.sha256(text.encode()).hexdigest()[:KEY_LENGTH]


def sha256_file(path: str | os.PathLike[str]) -> str:
    """SHA-256 hex digest of a file's bytes (scenario files, recorded logs)."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def write_json_atomic(path: str | os.PathLike[str], value: Any) -> Path:
    """Write ``value`` as indented JSON to ``path`` via a temporary file and ``os.replace``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            json.dump(value, fh, indent=1, sort_keys=True)
            fh.write("\n")
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def make_record(
    task: str,
    config: Mapping[str, Any],
    result: Mapping[str, Any],
    timing: Mapping[str, Any] | None = None,
    files: list[str] | None = None,
) -> dict[str, Any]:
    """A record of one finished run; ``seed`` and ``scenario_hash`` come from ``config``."""
    config = jsonable(config)
    return {
        "key": config_key(task, config),
        "task": task,
        "version": corridor_env.__version__,
        "config": config,
        "seed": config.get("seed"),
        "scenario_hash": config.get("scenario_hash"),
        "result": jsonable(result),
        "timing": jsonable(timing or {}),
        "files": [str(f) for f in files or []],
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
    }


class RecordStore:
    """The records of one results folder: ``<root>/records/<key>.json``."""

    def __init__(self, root: str | os.PathLike[str]) -> None:
        self.root = Path(root)
        self.directory = self.root / "records"

    def path(self, key: str) -> Path:
        """The file of the record ``key``."""
        return self.directory / f"{key}.json"

    def has(self, key: str) -> bool:
        """True when the record ``key`` exists (it was written completely)."""
        return self.path(key).is_file()

    def write(self, record: Mapping[str, Any]) -> Path:
        """Store ``record`` atomically under its key."""
        missing = [f for f in RECORD_FIELDS if f not in record]
        if missing:
            raise ValueError(f"record lacks field(s) {', '.join(missing)}")
        return write_json_atomic(self.path(record["key"]), dict(record))

    def load(self, key: str) -> dict[str, Any]:
        """Read the record ``key``; a malformed file raises ``ValueError`` naming it."""
        return self._read(self.path(key))

    def keys(self) -> list[str]:
        """Keys of every stored record, sorted."""
        if not self.directory.is_dir():
            return []
        return sorted(p.stem for p in self.directory.glob("*.json"))

    def __iter__(self) -> Iterator[dict[str, Any]]:
        for key in self.keys():
            yield self.load(key)

    def __len__(self) -> int:
        return len(self.keys())

    @staticmethod
    def _read(path: Path) -> dict[str, Any]:
        try:
            record = json.loads(path.read_text(encoding="utf-8"))
        except json.JSONDecodeError as exc:
            raise ValueError(f"{path}: not valid JSON (line {exc.lineno}): {exc.msg}") from None
        if not isinstance(record, dict):
            raise ValueError(f"{path}: a record must be a JSON object")
        missing = [f for f in RECORD_FIELDS if f not in record]
        if missing:
            raise ValueError(f"{path}: record lacks field(s) {', '.join(missing)}")
        return record
