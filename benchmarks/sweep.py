"""Resumable sweeps of benchmark tasks, and ``--check`` of stored records.

``run_sweep(task, configs, opts)`` runs every config whose record is not yet stored
under ``opts.out/records`` (in parallel, see `benchmarks.parallel`), stores each record
atomically the moment its task finishes, and returns all records in config order. A sweep
killed midway and run again continues where it stopped and ends with the same records
as an uninterrupted one.

A task returns a dict of JSON-able values; its ``"timing"`` entry (wall-clock figures)
is kept apart in the record and never compared, the rest is the deterministic result.
Tasks never write files: a task's ``"files"`` entry maps paths relative to the results
folder to objects with a ``save(path)`` method (atomic), which the sweep saves before it
stores the record; a record whose files have gone missing is run again.

``check_records(root, ...)`` re-runs a sample of the stored records and compares each
result bit for bit (canonical JSON) with the stored one; a record whose key no longer
matches its task, version and configuration is reported as tampered.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from benchmarks.options import CommonOptions
from benchmarks.parallel import Task, run_tasks
from benchmarks.records import RecordStore, canonical_json, config_key, jsonable, make_record
from corridor_env.registry import load_object

__all__ = ["CheckOutcome", "check_records", "run_check", "run_sweep", "task_name"]

PROGRESS_DELAY_S = 2.0
"""Progress bars appear only for sweeps running longer than this [s]."""


def task_name(task: Task) -> str:
    """``"module:function"`` of a module-level task, as stored in its records."""
    name = f"{task.__module__}:{task.__qualname__}"
    if "<" in task.__qualname__ or "." in task.__qualname__:
        raise ValueError(f"task {name} must be a module-level function (workers import it)")
    return name


def run_sweep(
    task: Task,
    configs: Sequence[Mapping[str, Any]],
    opts: CommonOptions,
    desc: str = "runs",
) -> list[dict[str, Any]]:
    """Run ``task`` on every config not already stored; return all records in config order."""
    name = task_name(task)
    store = RecordStore(opts.out)
    configs = [jsonable(c) for c in configs]
    keys = [config_key(name, c) for c in configs]
    if len(set(keys)) != len(keys):
        raise ValueError(f"{desc}: the sweep lists the same configuration twice")
    records: dict[str, dict[str, Any]] = {}
    for key in keys:
        if store.has(key):
            record = store.load(key)
            _verify_key(store.path(key), record)
            if all((opts.out / f).is_file() for f in record.get("files", [])):
                records[key] = record
    todo = [i for i, k in enumerate(keys) if k not in records]
    with tqdm(total=len(keys), initial=len(keys) - len(todo), desc=desc, unit="run",
              delay=PROGRESS_DELAY_S, file=sys.stderr) as bar:
        runs = run_tasks(task, [configs[i] for i in todo], opts.out, jobs=opts.jobs,
                         backend=opts.backend, address=opts.address)
        for j, output in runs:
            config = configs[todo[j]]
            record = _record(name, config, output)
            for relative, artifact in output.get("files", {}).items():
                artifact.save(opts.out / relative)
            store.write(record)
            records[record["key"]] = record
            bar.update(1)
    return [records[k] for k in keys]


def _record(name: str, config: dict[str, Any], output: Mapping[str, Any]) -> dict[str, Any]:
    if not isinstance(output, Mapping):
        raise ValueError(f"task {name} must return a dict, got {type(output).__name__}")
    result = {k: v for k, v in output.items() if k not in ("timing", "files")}
    files = sorted(output.get("files", {}))
    for f in files:
        if Path(f).is_absolute() or ".." in Path(f).parts:
            raise ValueError(f"task {name}: file {f!r} must be relative, inside the results folder")
    return make_record(name, config, result, output.get("timing"), files)


def _verify_key(path: Path, record: Mapping[str, Any]) -> None:
    expected = config_key(record["task"], record["config"], record["version"])
    if record["key"] != expected or path.stem != expected:
        raise ValueError(
            f"{path}: key does not match its task, version and config (edited or tampered "
            f"record); expected {expected}"
        )


@dataclass(frozen=True)
class CheckOutcome:
    """The check of one record: ``status`` is ``identical``, ``different`` or ``tampered``."""

    key: str
    task: str
    status: str
    detail: str = ""


def _sample(keys: list[str], n: int) -> list[str]:
    """``n`` keys spread evenly over the sorted keys (all when ``n`` is 0 or too large)."""
    if n == 0 or n >= len(keys):
        return keys
    picks = np.unique(np.linspace(0, len(keys) - 1, n).round().astype(int))
    return [keys[i] for i in picks]


def _differences(stored: Any, fresh: Any, prefix: str = "") -> list[str]:
    """Paths of the entries that differ between two JSON values."""
    if isinstance(stored, dict) and isinstance(fresh, dict):
        out: list[str] = []
        for k in sorted(set(stored) | set(fresh)):
            out += _differences(stored.get(k), fresh.get(k), f"{prefix}.{k}" if prefix else k)
        return out
    return [] if canonical_json(stored) == canonical_json(fresh) else [prefix or "<result>"]


def check_records(
    root: str | Path,
    sample: int = 5,
    *,
    jobs: int = 1,
    backend: str = "local",
    address: str | None = None,
) -> list[CheckOutcome]:
    """Re-run ``sample`` of the records under ``root`` (0: all) and compare the results."""
    store = RecordStore(root)
    keys = _sample(store.keys(), sample)
    if not keys:
        raise ValueError(f"--check {root}: no records in {store.directory}")
    outcomes: dict[str, CheckOutcome] = {}
    by_task: dict[str, list[dict[str, Any]]] = {}
    for key in keys:
        record = store.load(key)
        try:
            _verify_key(store.path(key), record)
        except ValueError as exc:
            outcomes[key] = CheckOutcome(key, str(record["task"]), "tampered", str(exc))
            continue
        by_task.setdefault(record["task"], []).append(record)
    for name, records in by_task.items():
        task = load_object(name)
        configs = [r["config"] for r in records]
        for i, output in run_tasks(task, configs, root, jobs=jobs, backend=backend,
                                   address=address):
            record = records[i]
            fresh = jsonable(_record(name, record["config"], output)["result"])
            diff = _differences(record["result"], fresh)
            status = "different" if diff else "identical"
            outcomes[record["key"]] = CheckOutcome(record["key"], name, status, ", ".join(diff))
    return [outcomes[k] for k in keys]


def run_check(opts: CommonOptions) -> int:
    """``--check DIR``: print one line per re-run record; exit status 1 unless all identical."""
    assert opts.check is not None
    outcomes = check_records(opts.check, opts.check_sample, jobs=opts.jobs,
                             backend=opts.backend, address=opts.address)
    total = len(RecordStore(opts.check))
    print(f"check {opts.check}: re-ran {len(outcomes)} of {total} records")
    for o in outcomes:
        line = f"  {o.key}  {o.status:<9}  {o.task}"
        print(line + (f"  [{o.detail}]" if o.detail else ""))
    bad = [o for o in outcomes if o.status != "identical"]
    print("all identical" if not bad else f"{len(bad)} record(s) NOT identical")
    return 0 if not bad else 1
